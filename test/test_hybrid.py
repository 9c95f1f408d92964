"""
Tests of the history_backtrack behaviour: its transitions, its agent and its scenario.

The hybrid follows its remembered consensus point while cut off, as history
following does, and back-tracks where history following would halt for good.
"""

from dataclasses import replace
from itertools import groupby
import math

from consensus_agent.behaviours import (
    Agent, AgentParams, BEHAVIOURS, from_backtrack, from_brake, from_detour, from_halted,
    from_history, from_history_halted, from_history_hybrid, from_seek, from_wait,
    history_exhausted, HYBRID, hybrid_lost_mode, leave_hold_hybrid, lost_mode, Mode,
    next_mode, PAPER_BEHAVIOURS, seek_stalled, Situation)
from consensus_agent.model import step as model_step, UnicycleState
from consensus_agent.scenario import MotionLimits
from consensus_agent.scenario_loader import (BEHAVIOURS as LOADER_BEHAVIOURS, load_scenario,
                                             merged_scenario_dict, scenario_from_dict,
                                             ScenarioError)
from consensus_sim.batch import simulate
from consensus_sim.generator import generate
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

BASE = Situation(
    behaviour=HYBRID, step=50, step_min=10, connected=False, r=100.0, ccr=30.0,
    stopped=False, mode_steps=0, b1=5, b2=10, backtrack_max_steps=20, has_memory=True,
    turn_done=False, history_timeout_steps=60)

T = 0.2
A_T = 2.5 * T
LIMITS = MotionLimits(v_max=10.0, v_min=-10.0, accel=2.5, decel=12.5,
                      omega_max=math.radians(30.0) / T)
ANGLES = np.radians(np.linspace(-90, 90, 181))


def sit(**changes):
    """Return the base situation (the hybrid, cut off, with a memory) with changes."""
    return replace(BASE, **changes)


# --- names ------------------------------------------------------------------------------

def test_the_hybrid_is_a_fifth_behaviour():
    assert BEHAVIOURS == ('memoryless', 'peer', 'backtracking', 'history', HYBRID)
    assert PAPER_BEHAVIOURS == ('memoryless', 'peer', 'backtracking', 'history')
    assert LOADER_BEHAVIOURS == BEHAVIOURS


# --- transitions ----------------------------------------------------------------------------

def test_hybrid_lost_mode_follows_memory_or_backtracks():
    assert hybrid_lost_mode(sit()) == Mode.HISTORY
    assert hybrid_lost_mode(sit(has_memory=False)) == Mode.BACKTRACK_BRAKE


@pytest.mark.parametrize('memory, expected', [(True, Mode.HISTORY),
                                              (False, Mode.BACKTRACK_BRAKE)])
def test_lost_mode_of_the_hybrid_never_waits(memory, expected):
    s = sit(has_memory=memory)
    assert lost_mode(s) == expected
    assert from_seek(s) == expected
    assert from_brake(replace(s, r=10.0, stopped=True)) == expected
    assert from_halted(replace(s, r=10.0, stopped=True)) == expected


@pytest.mark.parametrize('changes, expected', [
    ({}, False),                                        # on its way, cut off
    ({'r': 30.0}, True),                                # arrived, still cut off
    ({'r': 0.0}, True),
    ({'mode_steps': 59}, False),                        # one step short of the bound
    ({'mode_steps': 60}, True),                         # cut off too long
    ({'mode_steps': 500}, True),
    ({'connected': True, 'r': 0.0}, False),             # heard: nothing to give up
    ({'connected': True, 'mode_steps': 60}, False),
])
def test_history_exhausted(changes, expected):
    assert history_exhausted(sit(**changes)) is expected


@pytest.mark.parametrize('changes, expected', [
    ({}, Mode.HISTORY),
    ({'r': 30.001}, Mode.HISTORY),
    ({'r': 30.0}, Mode.BACKTRACK_BRAKE),                # where history would halt
    ({'mode_steps': 60}, Mode.BACKTRACK_BRAKE),         # the bound
    ({'connected': True}, Mode.SEEK),
    ({'connected': True, 'r': 0.0, 'mode_steps': 99}, Mode.SEEK),
])
def test_from_history_hybrid(changes, expected):
    assert from_history_hybrid(sit(**changes)) == expected
    assert from_history(sit(**changes)) == expected     # dispatched by behaviour


def test_from_history_is_unchanged_for_history_following():
    history = sit(behaviour='history', history_timeout_steps=1)
    assert from_history(replace(history, r=30.0)) == Mode.HISTORY_HALTED
    assert from_history(replace(history, mode_steps=10 ** 6)) == Mode.HISTORY
    assert from_history(replace(history, connected=True)) == Mode.SEEK


@pytest.mark.parametrize('changes, expected', [
    ({}, Mode.HISTORY), ({'has_memory': False}, Mode.BACKTRACK_BRAKE),
    ({'connected': True}, Mode.SEEK)])
def test_leave_hold_hybrid(changes, expected):
    assert leave_hold_hybrid(sit(**changes)) == expected
    assert from_wait(sit(**changes)) == expected
    assert from_history_halted(sit(**changes)) == expected


def test_hold_modes_are_unchanged_for_the_paper_behaviours():
    assert from_wait(sit(behaviour='memoryless')) == Mode.WAIT
    assert from_history_halted(sit(behaviour='history', r=0.0)) == Mode.HISTORY_HALTED


def test_the_way_out_is_back_tracking():
    assert from_detour(sit(mode_steps=3)) == Mode.BACKTRACK_BRAKE
    assert from_backtrack(sit(mode_steps=4, connected=True)) == Mode.BACKTRACK
    assert from_backtrack(sit(mode_steps=5, connected=True)) == Mode.BACKTRACK_STOP
    assert from_backtrack(sit(mode_steps=19)) == Mode.BACKTRACK
    assert from_backtrack(sit(mode_steps=20)) == Mode.BACKTRACK_STOP


@pytest.mark.parametrize('changes, expected', [
    ({}, False),                                        # making progress
    ({'seek_idle_steps': 99}, False),                   # one step short of the bound
    ({'seek_idle_steps': 100}, True),                   # no progress for stall_steps
    ({'seek_idle_steps': 100, 'r': 90.0}, True),        # at the stall radius
    ({'seek_idle_steps': 100, 'r': 90.001}, False),     # beyond it: not near the goal
    ({'seek_idle_steps': 100, 'gathered': False}, False),   # a neighbour is still far off
    ({'seek_idle_steps': 100, 'r': 30.0}, False),       # arrived: brake, as history does
    ({'seek_idle_steps': 100, 'connected': False}, False),  # cut off: the lost rule
])
def test_seek_stalled(changes, expected):
    s = sit(**{'connected': True, 'r': 60.0, 'stall_steps': 100, 'stall_radius': 90.0,
               **changes})
    assert seek_stalled(s) is expected
    assert from_seek(s) == (Mode.BACKTRACK_BRAKE if expected else from_seek(
        replace(s, seek_idle_steps=0)))


def test_a_stalled_seek_backtracks_only_in_the_hybrid():
    stalled = sit(connected=True, r=60.0, stall_steps=100, stall_radius=90.0,
                  seek_idle_steps=10 ** 6)
    assert from_seek(stalled) == Mode.BACKTRACK_BRAKE
    for behaviour in PAPER_BEHAVIOURS:
        assert from_seek(replace(stalled, behaviour=behaviour)) == Mode.SEEK


SITUATIONS = st.builds(
    Situation, behaviour=st.just(HYBRID), step=st.integers(1, 3000),
    step_min=st.integers(0, 20), connected=st.booleans(),
    r=st.sampled_from([0.0, 29.9, 30.0, 30.1, 500.0, math.inf]), ccr=st.just(30.0),
    stopped=st.booleans(), mode_steps=st.integers(0, 200), b1=st.integers(1, 20),
    b2=st.integers(1, 20), backtrack_max_steps=st.integers(20, 200),
    has_memory=st.booleans(), turn_done=st.booleans(),
    history_timeout_steps=st.integers(1, 200))


@settings(max_examples=300, deadline=None)
@given(mode=st.sampled_from(list(Mode)), s=SITUATIONS)
def test_the_hybrid_never_enters_a_mode_that_waits_while_cut_off(mode, s):
    new = next_mode(mode, s)
    assert new not in (Mode.WAIT, Mode.HISTORY_HALTED)
    if not s.connected and new in (Mode.BRAKE, Mode.HALTED):
        pytest.fail(f'{mode.name} -> {new.name} while cut off')


# --- the agent, in a closed loop ------------------------------------------------------------

def make_params(**changes):
    """Return a test agent's parameters (the paper's case B, per second)."""
    params = AgentParams(
        period=T, limits=LIMITS, ccr=30.0, step_min=10, b1=5, b2=10,
        phi_b=math.radians(45.0), backtrack_max_steps=20, processing_delay=0.1,
        link_delays={3: 0.0}, peer_gain=0.1, peer_timeout=0.3)
    return replace(params, **changes)


class Loop:
    """
    One hybrid agent (id 1) hearing robot 3 at a fixed position when ``heard``.

    With ``spread`` it hears robots 3 and 5 instead, at ``goal`` -/+ (0, spread):
    its consensus point is still ``goal``, and the two are ``spread`` from it.
    """

    def __init__(self, goal=(300.0, 0.0), spread=None, **changes):
        """Create the agent at the origin, heading east."""
        peers = (3,) if spread is None else (3, 5)
        self.agent = Agent(1, peers, HYBRID,
                           make_params(link_delays=dict.fromkeys(peers, 0.0), **changes))
        self.goal = goal
        self.spread = spread
        self.state = UnicycleState(0.0, 0.0, 0.0)
        self.k = 0

    def step(self, heard=True, scan=None):
        """Step once and integrate the command."""
        self.k += 1
        t = self.k * T
        if heard and self.spread is None:
            assert self.agent.receive(3, t, *self.goal)
        elif heard:
            x, y = self.goal
            assert self.agent.receive(3, t, x, y - self.spread)
            assert self.agent.receive(5, t, x, y + self.spread)
        cmd = self.agent.step(t, self.state, scan)
        self.state = model_step(self.state, cmd.v, cmd.omega, T)
        return cmd

    def run(self, n, **kwargs):
        """Run ``n`` steps; return the commands."""
        return [self.step(**kwargs) for _ in range(n)]


def runs(commands):
    """Return the modes of ``commands`` as (mode, count) runs."""
    return [(mode, len(list(group))) for mode, group in groupby(c.mode for c in commands)]


def until(loop, predicate, limit=1000, **kwargs):
    """Step ``loop`` until ``predicate()`` holds; return the commands."""
    out = []
    while not predicate():
        assert len(out) < limit, f'not reached in {limit} steps; mode {loop.agent.mode!r}'
        out.append(loop.step(**kwargs))
    return out


def test_hybrid_backtracks_at_its_remembered_point_and_retraces_its_way():
    loop = Loop()
    loop.run(30)                                 # startup, then toward (300, 0)
    assert loop.agent.mode == Mode.SEEK and loop.agent.memory == pytest.approx((300.0, 0.0))
    commands = until(loop, lambda: loop.agent.mode == Mode.BACKTRACK, heard=False)
    modes = runs(commands)
    assert [m for m, _ in modes] == [Mode.SEEK, Mode.HISTORY, Mode.BACKTRACK_BRAKE,
                                     Mode.BACKTRACK]
    following = modes[1][1]
    history = commands[1:1 + following]
    assert all(c.goal == pytest.approx((300.0, 0.0)) for c in history)
    assert all(c.r > 30.0 for c in history)
    assert commands[1 + following].r <= 30.0     # arrived, still cut off: back-track
    assert loop.agent.counters.backtracks == 1
    # The first reverse may run past backtrack_max_steps (20), up to 20 + 2 m steps
    # (m: the steps in HISTORY), to retrace the way it drove following its memory.
    assert following > 10
    reverse = until(loop, lambda: loop.agent.mode != Mode.BACKTRACK, heard=False)
    assert reverse[-1].mode == Mode.BACKTRACK_STOP
    assert 1 + len(reverse) - 1 == 20 + 2 * following      # commands in BACKTRACK
    assert min(c.v for c in reverse) == LIMITS.v_min
    assert loop.state.x < 300.0 - 30.0 - 10.0 * following * T / 2


def test_hybrid_recovers_like_back_tracking_once_heard_again():
    loop = Loop()
    loop.run(30)
    until(loop, lambda: loop.agent.mode == Mode.BACKTRACK and loop.agent.mode_steps >= 40,
          heard=False)
    assert math.hypot(loop.state.x - 300.0, loop.state.y) > 30.0
    out = until(loop, lambda: loop.agent.mode == Mode.HALTED, heard=True)
    assert [m for m, _ in runs(out)] == [Mode.BACKTRACK_STOP, Mode.TURN, Mode.DETOUR,
                                         Mode.SEEK, Mode.BRAKE, Mode.HALTED]
    assert dict(runs(out))[Mode.DETOUR] == 10
    assert math.hypot(loop.state.x - 300.0, loop.state.y) <= 30.0
    assert loop.agent.counters.backtracks == 1


def test_later_backtracks_reverse_as_back_tracking_does():
    loop = Loop()
    loop.run(30)
    commands = loop.run(600, heard=False)
    modes = runs(commands)
    reverses = [n for m, n in modes if m == Mode.BACKTRACK]
    assert len(reverses) >= 3
    assert reverses[0] > 20 and all(n == 20 for n in reverses[1:-1])
    assert Mode.HISTORY not in [m for m, _ in modes[3:]]      # no memory chase once out
    assert not {Mode.WAIT, Mode.HISTORY_HALTED, Mode.HALTED} & {m for m, _ in modes}


def test_hybrid_gives_up_on_memory_after_the_bound_when_blocked():
    wall = (np.full(181, 3.0), ANGLES)           # something 3 px ahead: rule 1 halts it
    loop = Loop(goal=(500.0, 0.0), history_timeout=2.0)
    loop.run(12)
    assert loop.agent.mode == Mode.SEEK
    commands = loop.run(400, heard=False, scan=wall)
    modes = runs(commands)
    assert modes[0] == (Mode.SEEK, 1)
    # Held at rest by the obstacle: BACKTRACK_BRAKE passes straight on to BACKTRACK.
    assert modes[1][0] == Mode.HISTORY and modes[2][0] == Mode.BACKTRACK
    assert loop.agent.counters.backtracks >= 1
    # The bound: the straight drive to the point at v_max plus history_timeout.
    r0 = commands[1].r
    assert r0 > 450.0
    assert modes[1][1] == math.ceil((r0 / LIMITS.v_max + 2.0) / T - 1e-9)
    assert all(c.r > 30.0 for c in commands[1:1 + modes[1][1]])


WALL = (np.full(181, 3.0), ANGLES)              # something 3 px ahead: rule 1 halts it


def test_hybrid_backtracks_out_of_a_stalled_seek_while_connected():
    """A goal near by that it cannot get closer to (halted by rule 1) is left by a back-track."""
    loop = Loop(goal=(60.0, 0.0), stall_timeout=4.0)
    commands = loop.run(70, heard=True, scan=WALL)
    modes = runs(commands)
    # Held at rest, r stays 60: the first SEEK step sets the least r, then 20 steps
    # (4 s) without progress, and it back-tracks, heard: the reverse lasts b1 steps
    # (at rest, BACKTRACK_BRAKE passes straight on to BACKTRACK).
    assert modes[:3] == [(Mode.STARTUP, 10), (Mode.SEEK, 1 + 20), (Mode.BACKTRACK, 5)]
    assert [m for m, _ in modes[3:6]] == [Mode.BACKTRACK_STOP, Mode.TURN, Mode.DETOUR]
    assert loop.agent.counters.backtracks >= 1
    assert all(c.r > 30.0 and c.heard == (3,) for c in commands[10:])


def test_seek_that_gets_closer_never_stalls():
    loop = Loop(goal=(2000.0, 0.0), stall_timeout=1.0, stall_radius=1000.0)
    commands = loop.run(400)
    assert {c.mode for c in commands[10:]} == {Mode.SEEK}
    assert all(c.r <= 1000.0 * 30.0 for c in commands[10:])      # near all the way
    assert loop.agent.counters.backtracks == 0


def test_a_seek_far_from_its_goal_never_stalls():
    """Held up 300 px from the goal (beyond 3 ccr) it keeps seeking, as history does."""
    loop = Loop(goal=(300.0, 0.0), stall_timeout=4.0)
    commands = loop.run(400, scan=WALL)
    assert {c.mode for c in commands[10:]} == {Mode.SEEK}
    assert loop.agent.counters.backtracks == 0


@pytest.mark.parametrize('spread, stalls', [(80.0, True), (100.0, False)])
def test_a_seek_stalls_only_once_the_neighbours_have_gathered(spread, stalls):
    """
    Held up 60 px from the goal, with its two neighbours ``spread`` from it.

    Within 3 ccr (90 px) they have gathered and it back-tracks after 4 s; a
    neighbour farther off is still on its way, and it keeps seeking.
    """
    loop = Loop(goal=(60.0, 0.0), spread=spread, stall_timeout=4.0)
    commands = loop.run(400, scan=WALL)
    assert all(c.heard == (3, 5) and c.r == pytest.approx(60.0) for c in commands[10:31])
    assert (loop.agent.counters.backtracks >= 1) is stalls
    if stalls:
        assert runs(commands)[1] == (Mode.SEEK, 1 + 20)
    else:
        assert {c.mode for c in commands[10:]} == {Mode.SEEK}


def test_a_step_away_from_the_goal_starts_the_stall_count_over():
    """
    Nineteen steps near the goal, one with it beyond 3 ccr, and so on: never 20 in a row.

    The agent is held at rest, so r only depends on where the goal is.
    """
    loop = Loop(goal=(60.0, 0.0), stall_timeout=4.0)
    commands = loop.run(10, scan=WALL)
    for _ in range(20):
        loop.goal = (60.0, 0.0)
        commands += loop.run(19, scan=WALL)
        loop.goal = (300.0, 0.0)
        commands += loop.run(1, scan=WALL)
    assert {c.mode for c in commands[10:]} == {Mode.SEEK}
    assert loop.agent.counters.backtracks == 0
    loop.goal = (60.0, 0.0)
    commands = loop.run(21, scan=WALL)                  # 1 + 20 in a row: it stalls
    assert commands[-1].mode == Mode.BACKTRACK


def test_hybrid_without_memory_backtracks_instead_of_waiting():
    loop = Loop()
    commands = loop.run(14, heard=False)
    # At rest: BACKTRACK_BRAKE passes straight on to BACKTRACK.
    assert runs(commands) == [(Mode.STARTUP, 10), (Mode.BACKTRACK, 4)]
    assert loop.agent.counters.backtracks == 1
    assert loop.agent.memory is None


def test_hybrid_is_history_following_while_connected():
    hybrid, history = Loop(), Loop()
    history.agent = Agent(1, (3,), 'history', make_params())
    for _ in range(250):
        a, b = hybrid.step(), history.step()
        assert (a.v, a.omega, a.mode) == (b.v, b.omega, b.mode)
    assert hybrid.agent.mode == Mode.HALTED


def test_random_connectivity_never_waits_or_halts_cut_off():
    rng = np.random.default_rng(7)
    loop = Loop()
    heard = True
    for _ in range(3000):
        if rng.random() < 0.03:
            heard = not heard
        cmd = loop.step(heard=heard)
        assert cmd.mode not in (Mode.WAIT, Mode.HISTORY_HALTED)
        assert LIMITS.v_min <= cmd.v <= LIMITS.v_max


def test_params_from_scenario_carry_the_timeout():
    scenario = load_scenario('case_b_3pct')
    assert scenario.consensus.history_timeout_s == 10.0
    assert AgentParams.from_scenario(scenario, 0).history_timeout == 10.0


# --- the scenario field -------------------------------------------------------------------

def test_loader_reads_and_checks_history_timeout():
    data = merged_scenario_dict('case_b_3pct')
    data['consensus']['history_timeout_s'] = 25
    assert scenario_from_dict(data).consensus.history_timeout_s == 25.0
    for bad in (0, -1.0, 'ten', True, float('nan')):
        data['consensus']['history_timeout_s'] = bad
        with pytest.raises(ScenarioError, match='consensus.history_timeout_s'):
            scenario_from_dict(data)


def test_loader_accepts_the_hybrid_as_run_behaviour():
    data = merged_scenario_dict('case_b_3pct')
    data['run']['behaviour'] = HYBRID
    assert scenario_from_dict(data).behaviour == HYBRID


# --- whole runs -------------------------------------------------------------------------------

def test_false_consensus_of_history_following_is_recovered_by_the_hybrid():
    """Regression: the paper's Fig. 7 situation, config/false_consensus.yaml."""
    scenario = load_scenario('false_consensus')
    history = simulate(scenario, 'history').outcome
    assert history.false_consensus and history.false_consensus_agents == [2]
    assert not history.reached
    hybrid = simulate(scenario, HYBRID).outcome
    assert hybrid.reached and not hybrid.false_consensus
    assert hybrid.backtracks[1] >= 1
    assert hybrid.time_s == pytest.approx(80.2)


def test_hybrid_is_history_following_step_for_step_without_a_false_consensus():
    scenario = load_scenario('case_c_5pct')
    a, b = simulate(scenario, 'history'), simulate(scenario, HYBRID)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.modes, b.modes)
    assert b.outcome.reached and b.outcome.time_s == a.outcome.time_s


def test_hybrid_leaves_a_meeting_point_on_an_obstacle():
    """
    Regression: arena_s140_z0300 of the study (seed 140, 3 % zones).

    The group's meeting point ends up on an obstacle; history following (and the
    hybrid without the stalled-seek rule) circles it at full speed for the whole
    run (2500 steps), connected all the while.
    """
    data = generate(140, 0.03)
    scenario = scenario_from_dict(data, data['name'])
    history = simulate(scenario, 'history', steps=1000)     # 200 s; it never gets there
    assert not history.outcome.reached and not history.outcome.false_consensus
    assert np.all(history.modes[-1] == Mode.SEEK) and np.all(history.states[-1, :, 3] > 0.0)
    hybrid = simulate(scenario, HYBRID).outcome
    assert hybrid.reached and not hybrid.false_consensus
    assert sum(hybrid.backtracks) >= 1


def test_the_stall_rule_stays_out_of_a_seek_that_gets_there():
    """
    Regression: arena_s76_z0300 of the study (seed 76, 3 % zones).

    History following reaches consensus in 68 s.  With a stall rule that counted
    every seek step (20 s without progress, at any distance, neighbours anywhere)
    the hybrid back-tracked on the way there and never reached it; now it is
    history following step for step.
    """
    data = generate(76, 0.03)
    scenario = scenario_from_dict(data, data['name'])
    a, b = simulate(scenario, 'history'), simulate(scenario, HYBRID)
    assert a.outcome.reached and a.outcome.time_s == pytest.approx(68.0)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.modes, b.modes)
    assert sum(b.outcome.backtracks) == 0
