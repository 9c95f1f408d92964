"""consensus.backtrack_growth (ours): back-tracks in a row that hear nobody reverse longer."""

import math

from consensus_agent.behaviours import Agent, AgentParams, Mode
from consensus_agent.model import UnicycleState
from consensus_agent.scenario_loader import merged_scenario_dict, scenario_from_dict, \
    ScenarioError
from consensus_sim.batch import simulate
from consensus_sim.study_runs import resolve, Task
from consensus_sim.sweep import scenario_with, Variant
from consensus_sim.vectorised import simulate_vectorised
import numpy as np
import pytest


def reverse_runs(growth: float, behaviour: str = 'backtracking', steps: int = 1400):
    """Return the lengths of an agent's BACKTRACK runs while it hears nobody at all."""
    scenario = scenario_with('open_arena', (('consensus.backtrack_growth', growth),))
    params = AgentParams.from_scenario(scenario, 0)
    agent = Agent(1, (2, 4, 6), behaviour, params)
    agent.mode, agent.step_count = Mode.SEEK, 50
    agent.memory = (400.0, 400.0)            # the hybrid follows it, then back-tracks
    state = UnicycleState(200.0, 200.0, 0.0, 0.0)
    runs, length = [], 0
    for k in range(steps):
        cmd = agent.step(10.0 + k * params.period, state)
        if cmd.mode == Mode.BACKTRACK:
            length += 1
        elif length:
            runs.append(length)
            length = 0
        # A unicycle that does as it is told (the commands are within the limits).
        x = state.x + cmd.v * math.cos(state.phi) * params.period
        y = state.y + cmd.v * math.sin(state.phi) * params.period
        state = UnicycleState(x, y, state.phi + cmd.omega * params.period, cmd.v)
    return runs, params.backtrack_max_steps


def test_without_growth_every_reverse_stops_at_the_cap():
    runs, cap = reverse_runs(1.0)
    assert len(runs) >= 5 and set(runs) == {cap}


def test_with_growth_each_unheard_back_track_reverses_longer_up_to_sixteen_times():
    runs, cap = reverse_runs(2.0, steps=2500)
    assert runs[:6] == [cap, 2 * cap, 4 * cap, 8 * cap, 16 * cap, 16 * cap]


def test_the_hybrid_grows_its_back_tracks_too():
    runs, cap = reverse_runs(2.0, 'history_backtrack', steps=1500)
    assert runs[0] >= cap and runs[1] >= 2 * cap


def test_hearing_a_neighbour_starts_the_growth_over():
    scenario = scenario_with('open_arena', (('consensus.backtrack_growth', 2.0),))
    agent = Agent(1, (2, 4, 6), 'backtracking', AgentParams.from_scenario(scenario, 0))
    agent._unheard_backtracks = 3
    assert agent._backtrack_cap() == 4 * agent.params.backtrack_max_steps
    agent.receive(2, 9.4, 300.0, 300.0)
    agent.step(10.0, UnicycleState(200.0, 200.0, 0.0, 0.0))
    assert agent._unheard_backtracks == 0
    assert agent._backtrack_cap() == agent.params.backtrack_max_steps


@pytest.mark.parametrize('value', [0.5, 5, 'twice'])
def test_bad_growth_names_the_field(value):
    data = merged_scenario_dict('open_arena')
    data['consensus'] = {**data['consensus'], 'backtrack_growth': value}
    with pytest.raises(ScenarioError, match=r'consensus\.backtrack_growth'):
        scenario_from_dict(data, 'test.yaml')


def test_the_vectorised_path_grows_the_back_tracks_as_the_agents_do():
    # The study's arena of seed 123 at 5 %: a robot cut off in a zone
    # back-tracks again and again, so the growth changes the run.
    runs = {}
    for growth in (1.0, 2.0):
        run = resolve(Task(123, 0.05, 'backtracking',
                           Variant(None, (('consensus.backtrack_growth', growth),))))
        scenario = scenario_from_dict(run.scenario, run.scenario['name'])
        runs[growth] = simulate(scenario, 'backtracking')
        fast = simulate_vectorised(scenario, 'backtracking')
        np.testing.assert_array_equal(fast.states, runs[growth].states)
        np.testing.assert_array_equal(fast.modes, runs[growth].modes)
        assert fast.outcome == runs[growth].outcome
    assert runs[1.0].states.shape != runs[2.0].states.shape or \
        not np.array_equal(runs[1.0].states, runs[2.0].states)
