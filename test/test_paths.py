"""The choice of simulator path: the vectorised one where it applies, the same runs."""

import dataclasses

from consensus_agent.scenario_loader import load_scenario
from consensus_sim import paths, study_runs, vectorised
from consensus_sim.batch import simulate
from consensus_sim.cli import main
from consensus_sim.large import large_scenario
from consensus_sim.study_runs import Task
from consensus_sim.sweep import Variant
from consensus_sim.vectorised import simulate_vectorised
import numpy as np
import pytest

LARGE = large_scenario(20, seed=2, zone_fraction=0.05, obstacles=1)


def test_auto_takes_the_vectorised_path_only_where_it_mirrors_a_large_enough_fleet():
    six = load_scenario('case_c_5pct')
    assert paths.choose_path(six, 'backtracking') == 'agents'
    assert paths.choose_path(LARGE, 'backtracking') == 'vectorised'
    assert paths.choose_path(LARGE, 'history') == 'vectorised'
    assert paths.choose_path(LARGE, 'history_backtrack') == 'vectorised'
    guard = dataclasses.replace(LARGE, avoidance=dataclasses.replace(LARGE.avoidance,
                                                                     turn_guard=True))
    assert paths.choose_path(guard, 'backtracking') == 'agents'
    assert paths.choose_path(six, 'backtracking', 'vectorised') == 'vectorised'
    assert paths.choose_path(LARGE, 'backtracking', 'agents') == 'agents'
    with pytest.raises(ValueError, match='expected one of auto, agents, vectorised'):
        paths.choose_path(six, 'backtracking', 'fastest')
    with pytest.raises(ValueError, match='no vectorised mirror'):
        paths.simulate_auto(guard, 'backtracking', path='vectorised', steps=5)


@pytest.mark.parametrize('behaviour', ['backtracking', 'history', 'history_backtrack'])
def test_both_paths_give_the_same_run(behaviour):
    auto = paths.simulate_auto(LARGE, behaviour, steps=400)
    agents = simulate(LARGE, behaviour, steps=400)
    assert auto.extra['path'] == 'vectorised'
    assert paths.simulate_auto(LARGE, behaviour, steps=3, path='agents').extra['path'] == \
        'agents'
    np.testing.assert_array_equal(auto.states, agents.states)
    np.testing.assert_array_equal(auto.modes, agents.modes)
    assert auto.outcome == agents.outcome


@pytest.mark.parametrize('behaviour', ['backtracking', 'history_backtrack'])
def test_a_study_row_is_the_same_on_either_path(monkeypatch, behaviour):
    calls = []

    def counted(*args, **kwargs):
        calls.append(args[1])
        return simulate_vectorised(*args, **kwargs)
    monkeypatch.setattr(vectorised, 'simulate_vectorised', counted)
    run = study_runs.resolve(Task(3, 0.05, behaviour, Variant(robots=14)))
    fast = study_runs.execute(run)
    assert calls == [behaviour]                      # the study took the vectorised path
    monkeypatch.setattr(paths, 'VECTORISED_FROM', 10 ** 9)
    slow = study_runs.execute(run)
    assert calls == [behaviour]
    assert fast['error'] is None and fast['steps_run'] > 50
    assert {k: v for k, v in fast.items() if k != 'wall_s'} == \
        {k: v for k, v in slow.items() if k != 'wall_s'}


def test_run_names_its_path_and_refuses_a_vectorised_run_it_cannot_mirror(capsys):
    assert main(['run', 'case_c_5pct', '--steps', '30', '--path', 'vectorised']) == 0
    assert 'vectorised path' in capsys.readouterr().err
    assert main(['run', 'case_c_5pct', '--steps', '30']) == 0
    assert 'agents path' in capsys.readouterr().err
    assert main(['run', 'case_c_5pct', '--safe', '--steps', '30', '--path', 'vectorised']) == 0
    # --safe says which options it set, as the scenario fields a file or --set would take.
    assert ('--safe: avoidance.clearance=2, laser.rear=true, avoidance.margin=0.1, '
            'consensus.backtrack_growth=2, avoidance.goal_bound=true') in capsys.readouterr().err
    # The hardware scenario's laser is mounted off the robot centre: not mirrored.
    assert main(['run', 'hardware_three_robots', '--steps', '5', '--path', 'vectorised']) == 2
    err = capsys.readouterr().err
    assert '--path vectorised' in err and 'no vectorised mirror' in err
