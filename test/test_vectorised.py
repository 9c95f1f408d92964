"""
Tests of the vectorised batch simulator against the per-agent one.

The vectorised path is meant to reproduce ``consensus_sim.batch.simulate``
bit for bit, so trajectories are compared for equality (the 1e-9 of the
requirement is a ceiling; the measured difference is zero).  The building
blocks are checked one by one against the scalar functions they mirror: the
transitions, the avoidance rules, the model step, the command limits, the
laser, the zone and obstacle tests, the contacts and the neighbour sums.
No ROS.
"""

import dataclasses
import itertools
import math

from consensus_agent import behaviours
from consensus_agent.avoidance import avoid
from consensus_agent.behaviours import Mode, Situation
from consensus_agent.compiled import compiled_available
from consensus_agent.geometry import PolygonSet
from consensus_agent.model import limit_command, step as model_step, UnicycleState
from consensus_agent.scenario import AvoidanceParams, LaserParams
from consensus_agent.scenario_loader import load_scenario
from consensus_sim.batch import simulate
from consensus_sim.generator import generated_scenario
from consensus_sim.large import large_scenario, large_scenario_dict
from consensus_sim.sweep import scenario_with
from consensus_sim.vectorised import (avoid_many, CulledBlocked, CulledPolygons,
                                      limit_commands, next_modes, robot_contacts_fast,
                                      row_sums, simulate_vectorised, SituationVec, SubsetLaser,
                                      SUPPORTED_BEHAVIOURS, unicycle_steps)
from consensus_sim.world import World
import numpy as np
import pytest

SHIPPED = ('open_arena', 'case_c_5pct', 'case_b_5pct', 'paper_set1_5pct')
MIRRORED = SUPPORTED_BEHAVIOURS
TOLERANCE = 1e-9

#: Small generated scenarios: random per-link delays (not multiples of T),
#: the laser turn side, zones, obstacles, ring and complete adjacency.
GENERATED = {
    'knn8_random_delays': {'n': 8, 'seed': 1, 'zone_fraction': 0.05, 'obstacles': 2,
                           'link_delay_s': 'random', 'area_per_robot': 30000.0},
    'ring10_laser_side': {'n': 10, 'seed': 2, 'zone_fraction': 0.08, 'obstacles': 3,
                          'turn_side': 'laser', 'area_per_robot': 20000.0,
                          'adjacency': 'ring', 'k': 2},
    'complete12_crowded': {'n': 12, 'seed': 3, 'zone_fraction': 0.05, 'obstacles': 2,
                           'adjacency': 'complete', 'link_delay_s': 'random',
                           'area_per_robot': 15000.0},
}

#: Above the brute-force threshold: grids, culled casting, culled zone tests.
CULLED = {'n': 60, 'seed': 4, 'zone_fraction': 0.04, 'obstacles': 3, 'link_delay_s': 'random',
          'turn_side': 'laser', 'area_per_robot': 8000.0, 'min_spacing': 15.0}


def assert_same_run(a, b):
    """Assert that two RunResults agree step for step (states, modes, heard, outcome)."""
    assert a.states.shape == b.states.shape, (a.steps, b.steps)
    diff = np.abs(a.states - b.states)
    worst = float(diff.max())
    if worst > TOLERANCE:
        k = int(np.nonzero(diff.max(axis=(1, 2)) > TOLERANCE)[0][0])
        raise AssertionError(f'states differ from step {k} on, by up to {worst:.3g}')
    mode_steps = np.nonzero((a.modes != b.modes).any(axis=1))[0]
    assert not len(mode_steps), f'modes differ from step {mode_steps[0]} on'
    assert np.array_equal(a.heard, b.heard)
    assert a.outcome == b.outcome
    assert a.extra['collision_points'] == b.extra['collision_points']


@pytest.fixture(scope='module')
def shipped():
    """Return the shipped six-agent scenarios by name."""
    return {name: load_scenario(name) for name in SHIPPED}


@pytest.fixture(scope='module')
def generated():
    """Return the small generated scenarios by name."""
    return {name: large_scenario(**opts) for name, opts in GENERATED.items()}


# --- whole runs ---------------------------------------------------------------------

@pytest.mark.parametrize('behaviour', MIRRORED)
@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_scenarios_match_the_per_agent_path(shipped, name, behaviour):
    scenario = shipped[name]
    reference = simulate(scenario, behaviour)
    result = simulate_vectorised(scenario, behaviour)
    assert_same_run(reference, result)
    assert np.array_equal(reference.states, result.states)     # bit for bit


@pytest.mark.parametrize('behaviour', MIRRORED)
@pytest.mark.parametrize('name', sorted(GENERATED))
def test_generated_scenarios_match_the_per_agent_path(generated, name, behaviour):
    scenario = generated[name]
    assert_same_run(simulate(scenario, behaviour, steps=200),
                    simulate_vectorised(scenario, behaviour, steps=200))


@pytest.mark.parametrize('behaviour', MIRRORED)
def test_the_clearance_option_matches_the_per_agent_path(behaviour):
    scenario = scenario_with('case_c_5pct', (('avoidance.clearance', 2.0),))
    reference = simulate(scenario, behaviour)
    assert np.array_equal(reference.states, simulate_vectorised(scenario, behaviour).states)


@pytest.mark.parametrize('field,value', [('avoidance.turn_guard', True),
                                         ('avoidance.neighbours', True),
                                         ('laser.mount', [2.0, 0.0, 0.0])])
def test_options_without_a_mirror_are_refused(field, value):
    scenario = scenario_with('case_c_5pct', ((field, value),))
    with pytest.raises(ValueError, match='no vectorised mirror'):
        simulate_vectorised(scenario, 'backtracking')


def test_above_the_brute_force_threshold_matches_the_per_agent_path():
    scenario = large_scenario(**CULLED)
    assert_same_run(simulate(scenario, 'backtracking', steps=100),
                    simulate_vectorised(scenario, 'backtracking', steps=100))


@pytest.mark.slow
@pytest.mark.parametrize('behaviour', MIRRORED)
def test_above_the_brute_force_threshold_matches_for_every_behaviour(behaviour):
    scenario = large_scenario(**CULLED)
    assert_same_run(simulate(scenario, behaviour, steps=400),
                    simulate_vectorised(scenario, behaviour, steps=400))


@pytest.mark.slow
@pytest.mark.parametrize('behaviour', ('backtracking', 'history'))
def test_whole_table_1_cell_without_early_stop(behaviour):
    scenario = load_scenario('case_a_5pct')
    assert_same_run(simulate(scenario, behaviour, steps=1500, early_stop=False),
                    simulate_vectorised(scenario, behaviour, steps=1500, early_stop=False))


def test_without_lasers_and_without_early_stop(shipped):
    scenario = shipped['case_c_5pct']
    assert_same_run(simulate(scenario, 'history', steps=400, lasers=False),
                    simulate_vectorised(scenario, 'history', steps=400, lasers=False))
    assert_same_run(simulate(scenario, 'backtracking', steps=250, early_stop=False),
                    simulate_vectorised(scenario, 'backtracking', steps=250,
                                        early_stop=False))


def test_255_agents_run_a_few_hundred_steps():
    scenario = large_scenario(255, seed=0, zone_fraction=0.03, obstacles=4)
    result = simulate_vectorised(scenario, 'backtracking', steps=300, early_stop=False)
    assert result.states.shape == (301, 255, 5)
    assert np.all(np.isfinite(result.states))
    assert result.outcome.steps_run == 300
    assert len(result.outcome.backtracks) == 255
    moved = np.hypot(*(result.states[-1, :, 0:2] - result.states[0, :, 0:2]).T)
    assert np.count_nonzero(moved > 1.0) > 100


def test_unmirrored_behaviour_is_refused(shipped):
    with pytest.raises(ValueError, match='unknown behaviour'):
        simulate_vectorised(shipped['open_arena'], 'nonsense')
    for behaviour in set(behaviours.BEHAVIOURS) - set(SUPPORTED_BEHAVIOURS):
        with pytest.raises(ValueError, match='no vectorised mirror'):
            simulate_vectorised(shipped['open_arena'], behaviour)
    with pytest.raises(ValueError, match='steps'):
        simulate_vectorised(shipped['open_arena'], 'history', steps=0)


# --- the building blocks ------------------------------------------------------------

def _situations():
    """Yield scalar situations covering every comparison the transitions make."""
    for behaviour, step, connected, r, stopped, mode_steps, memory, turn_done in \
            itertools.product(MIRRORED, (5, 10, 11), (False, True), (0.0, 30.0, 31.0, math.inf),
                              (False, True), (0, 4, 5, 9, 10, 19, 20, 25), (False, True),
                              (False, True)):
        yield Situation(behaviour=behaviour, step=step, step_min=10, connected=connected,
                        r=r, ccr=30.0, stopped=stopped, mode_steps=mode_steps, b1=5, b2=10,
                        backtrack_max_steps=20, has_memory=memory, turn_done=turn_done)
    # The hybrid's own fields: its history budget, the stalled seek, the retrace.
    for connected, r, stopped, mode_steps, memory, budget, idle, gathered, cap in \
            itertools.product((False, True), (0.0, 30.0, 31.0, 90.0, 91.0, math.inf),
                              (False, True), (0, 5, 19, 20, 25, 30), (False, True), (5, 30),
                              (99, 100), (False, True), (20, 26)):
        yield Situation(behaviour='history_backtrack', step=11, step_min=10,
                        connected=connected, r=r, ccr=30.0, stopped=stopped,
                        mode_steps=mode_steps, b1=5, b2=10, backtrack_max_steps=cap,
                        has_memory=memory, turn_done=False, history_timeout_steps=budget,
                        stall_steps=100, seek_idle_steps=idle, stall_radius=90.0,
                        gathered=gathered)


@pytest.mark.parametrize('finish_brake', [False, True])
def test_vectorised_transitions_equal_the_scalar_ones(finish_brake):
    cases = [dataclasses.replace(s, finish_brake=finish_brake) for s in _situations()]
    for behaviour in MIRRORED:
        group = [s for s in cases if s.behaviour == behaviour]
        for step in (5, 10, 11):
            rows = [s for s in group if s.step == step]

            def column(name):
                return np.array([getattr(s, name) for s in rows])
            vec = SituationVec(
                behaviour, step, 10, column('connected'), column('r'), 30.0,
                column('stopped'), column('mode_steps'), 5, 10, column('backtrack_max_steps'),
                column('has_memory'), column('turn_done'), finish_brake,
                column('history_timeout_steps'), 100, column('seek_idle_steps'), 90.0,
                column('gathered'))
            for mode in Mode:
                modes = np.full(len(rows), int(mode), dtype=np.int64)
                got = next_modes(modes, vec)
                expected = [int(behaviours.next_mode(mode, s)) for s in rows]
                assert got.tolist() == expected, (behaviour, step, mode)


@pytest.mark.parametrize('seed', [81, 90, 108])
def test_the_hybrids_ways_out_match_the_per_agent_path(seed):
    # Arenas where the hybrid leaves HISTORY for a back-track (81, 108) and
    # where its seek stalls near a gathered group (81, 90).
    scenario = generated_scenario(seed, 0.05)
    got = simulate_vectorised(scenario, 'history_backtrack')
    assert_same_run(simulate(scenario, 'history_backtrack'), got)
    before, after = got.modes[:-1], got.modes[1:]
    into = after == int(Mode.BACKTRACK_BRAKE)
    ways_out = int((into & (before == int(Mode.HISTORY))).sum()) + \
        int((into & (before == int(Mode.SEEK))).sum())
    assert ways_out > 0


def _study_arena(seed, fraction, sets=()):
    """Return the study's arena of ``seed`` at ``fraction`` with the fields ``sets``."""
    from consensus_agent.scenario_loader import scenario_from_dict
    from consensus_sim.study_runs import resolve, Task
    from consensus_sim.sweep import Variant
    run = resolve(Task(seed, fraction, 'backtracking', Variant(None, tuple(sets))))
    return scenario_from_dict(run.scenario, run.scenario['name'])


@pytest.mark.parametrize('behaviour', ['backtracking', 'history_backtrack'])
def test_the_safe_options_match_the_per_agent_path(behaviour):
    # SAFE_OPTIONS: the clearance, the rear laser's guard, the margin and
    # back-tracks that grow, on arenas where robots reverse and are cut off
    # (seed 123 at 5 %: a robot back-tracks in a loop inside a zone).
    from consensus_sim.contacts import SAFE_OPTIONS
    changed = set()
    for seed, fraction in ((123, 0.05), (81, 0.05)):
        scenario = _study_arena(seed, fraction, SAFE_OPTIONS)
        assert scenario.laser.rear and scenario.consensus.backtrack_growth == 2.0
        assert scenario.avoidance.goal_bound
        reference = simulate(scenario, behaviour)
        assert_same_run(reference, simulate_vectorised(scenario, behaviour))
        # No option is idle here: without each the run is another one.
        for field, off in (('laser.rear', False), ('consensus.backtrack_growth', 1.0),
                           ('avoidance.goal_bound', False)):
            other = simulate(_study_arena(seed, fraction, [
                (f, off if f == field else v) for f, v in SAFE_OPTIONS]), behaviour)
            if other.states.shape != reference.states.shape or \
                    not np.array_equal(other.states, reference.states):
                changed.add(field)
    assert changed == {'laser.rear', 'consensus.backtrack_growth', 'avoidance.goal_bound'}


def test_finish_brake_and_slow_turns_match_the_per_agent_path():
    for sets in ((('consensus.finish_brake', True),), (('consensus.slow_turns', True),)):
        changed = 0
        for behaviour in ('peer', 'backtracking', 'history'):
            scenario = scenario_with('case_c_5pct', sets)
            reference = simulate(scenario, behaviour)
            got = simulate_vectorised(scenario, behaviour)
            assert np.array_equal(reference.states, got.states), (sets, behaviour)
            assert np.array_equal(reference.modes, got.modes), (sets, behaviour)
            plain = simulate(load_scenario('case_c_5pct'), behaviour).states
            changed += plain.shape != got.states.shape or not np.array_equal(plain, got.states)
        assert changed, sets            # the option changes runs: the comparison covers it


def _random_scans(rng, count, beams):
    ranges = rng.uniform(0.0, 320.0, size=(count, beams))
    ranges[rng.random((count, beams)) < 0.3] = np.inf
    near = rng.random(count) < 0.3
    ranges[near] = np.minimum(ranges[near], rng.uniform(0.0, 12.0, size=(near.sum(), beams)))
    ranges[rng.random((count, beams)) < 0.02] = np.nan
    ranges[rng.random((count, beams)) < 0.02] = -1.0
    ranges[rng.random((count, beams)) < 0.05] = 150.0          # ties at the front threshold
    # Sparse rows: a few readings in an empty scan, so that every rule gets to fire.
    sparse = rng.random(count) < 0.4
    ranges[sparse] = np.inf
    for k in np.nonzero(sparse)[0]:
        beams_hit = rng.integers(0, beams, size=rng.integers(1, 4))
        ranges[k, beams_hit] = rng.choice([3.0, 6.0, 7.9, 8.0, 40.0, 149.0, 250.0],
                                          size=len(beams_hit))
    return ranges


@pytest.mark.parametrize('compiled', [False, True] if compiled_available() else [False],
                         ids=lambda c: 'compiled' if c else 'numpy')
@pytest.mark.parametrize('beams, fov', [(181, math.pi), (37, math.pi), (91, 2.0 * math.pi)])
def test_avoid_many_equals_avoid(beams, fov, compiled):
    rng = np.random.default_rng(beams)
    angles = np.linspace(-fov / 2.0, fov / 2.0, beams)
    params = AvoidanceParams()
    ranges = _random_scans(rng, 600, beams)
    goal = rng.choice([0.0, 0.3, -0.3, params.max_turn, -params.max_turn, 1e-3],
                      size=600) * rng.random(600)
    goal[::7] = 0.0
    stopping = rng.choice([0.0, 0.0, 2.0, 12.0], size=600)
    fraction = rng.random(600)
    # Goal distances, some among the readings' ranges, some with no goal (inf).
    distance = rng.choice([math.inf, 2.0, 7.0, 39.0, 149.5, 400.0], size=600)
    bounded = dataclasses.replace(AvoidanceParams(), clearance=3.0, goal_bound=True)
    changed = 0
    for params in (AvoidanceParams(), dataclasses.replace(AvoidanceParams(), clearance=3.0),
                   bounded):
        turn, halt, rule = avoid_many(ranges, angles, goal, params, 0.0, 300.0, stopping,
                                      fraction, compiled=compiled, goal_distance=distance)
        for k in range(len(ranges)):
            ref = avoid(ranges[k], angles, float(goal[k]), params, 0.0, 300.0,
                        float(stopping[k]), float(fraction[k]), goal_distance=float(distance[k]))
            assert (turn[k], bool(halt[k]), int(rule[k])) == (ref.turn, ref.halt, ref.rule), k
            if params is bounded:
                unbounded = avoid(ranges[k], angles, float(goal[k]), params, 0.0, 300.0,
                                  float(stopping[k]), float(fraction[k]))
                changed += unbounded != ref
        assert set(rule.tolist()) == {0, 1, 2, 3, 4}
    assert changed > 20             # the bound decides rows, so the comparison covers it


def test_unicycle_steps_equal_the_model():
    rng = np.random.default_rng(3)
    n = 4000
    states = np.column_stack([rng.uniform(10, 1000, n), rng.uniform(10, 700, n),
                              rng.uniform(-math.pi, math.pi, n), rng.uniform(-10, 10, n),
                              rng.uniform(-2, 2, n)])
    states[::5, 3] = 0.0
    v_next = np.where(rng.random(n) < 0.2, 0.0, states[:, 3] + rng.uniform(-2.5, 2.5, n))
    omega = rng.choice([0.0, 1e-4, -3e-3, 0.01, 2.6, -2.6], size=n) * rng.random(n)
    omega[::5] = 0.0
    v_next[::5] = 0.0
    got = unicycle_steps(states, v_next, omega, 0.2)
    for k in range(n):
        ref = model_step(UnicycleState(*states[k]), float(v_next[k]), float(omega[k]), 0.2)
        assert tuple(got[k]) == ref.as_tuple(), k


def test_limit_commands_equal_limit_command():
    scenario = load_scenario('case_c_5pct')
    lim = scenario.motion
    rng = np.random.default_rng(4)
    v = rng.uniform(lim.v_min, lim.v_max, 500)
    v_cmd = rng.uniform(-40, 40, 500)
    w_cmd = rng.uniform(-5, 5, 500)
    v_cmd[::9], w_cmd[::11] = np.nan, np.inf
    v_new, w_new = limit_commands(v, v_cmd, w_cmd, lim, 0.2)
    for k in range(500):
        ref = limit_command(UnicycleState(0.0, 0.0, 0.0, float(v[k])), float(v_cmd[k]),
                            float(w_cmd[k]), lim, 0.2)
        assert (v_new[k], w_new[k]) == ref


def _with_polygons(scenario):
    """Return ``scenario`` with a triangular obstacle and zone added (oblique edges)."""
    a = scenario.arena
    cx, cy = (a.x_min + a.x_max) / 2.0, (a.y_min + a.y_max) / 2.0
    tri = ((cx, cy), (cx + 90.0, cy + 17.0), (cx + 31.0, cy + 83.0))
    zone = ((cx - 200.0, cy - 50.0), (cx - 120.0, cy - 90.0), (cx - 130.0, cy + 40.0))
    return dataclasses.replace(scenario, obstacles=scenario.obstacles + (tri,),
                               zones=scenario.zones + (zone,))


@pytest.mark.parametrize('n, laser', [(6, LaserParams()), (120, LaserParams()),
                                      (120, LaserParams(beams=9, fov=math.pi)),
                                      (120, LaserParams(beams=73, fov=2.0 * math.pi))])
def test_subset_laser_equals_world_scan(n, laser):
    scenario = large_scenario(n, seed=n, obstacles=3, area_per_robot=6000.0, min_spacing=11.0)
    scenario = dataclasses.replace(_with_polygons(scenario), laser=laser)
    world = World(scenario)
    rng = np.random.default_rng(n)
    pos = np.array([(r.x, r.y) for r in scenario.robots])
    phi = rng.uniform(-math.pi, math.pi, n)
    # Some robots touching or overlapping others: rays from inside a disc.
    pos[1] = pos[0] + (7.0, 0.0)
    pos[3] = pos[2] + (3.0, 1.0)
    reference = world.scan(np.column_stack([pos, phi]))
    laser_sub = SubsetLaser(world)
    idx = np.arange(n)
    assert np.array_equal(laser_sub.scan(idx, pos, phi), reference)
    some = np.sort(rng.choice(n, size=n // 3, replace=False))
    assert np.array_equal(laser_sub.scan(some, pos, phi), reference[some])


def test_culled_zone_and_obstacle_tests_equal_the_world():
    scenario = _with_polygons(large_scenario(300, seed=5, zone_fraction=0.1, obstacles=6))
    world = World(scenario)
    rng = np.random.default_rng(5)
    a = scenario.arena
    pts = np.column_stack([rng.uniform(a.x_min - 3, a.x_max + 3, 20000),
                           rng.uniform(a.y_min - 3, a.y_max + 3, 20000)])
    # Points on and right next to edges and corners.
    corners = np.vstack([np.asarray(p, dtype=float) for p in scenario.obstacles + scenario.zones])
    pts = np.vstack([pts, corners, corners + 1e-12, corners - 5.0, corners + (5.0, 0.0)])
    assert np.array_equal(CulledPolygons(scenario.zones).contains(pts),
                          PolygonSet(scenario.zones).contains(pts))
    assert np.array_equal(CulledBlocked(world)(pts), world.blocked(pts))


def test_contacts_by_cell_lists_equal_the_world():
    scenario = large_scenario(200, seed=6, area_per_robot=3000.0, min_spacing=10.0)
    world = World(scenario)
    rng = np.random.default_rng(6)
    pos = np.array([(r.x, r.y) for r in scenario.robots])
    # Pairs at gaps around one diameter (10), a few of them exactly at it.
    for k in range(0, 120, 2):
        gap, angle = rng.choice([8.0, 9.999, 10.0, 10.5]), rng.uniform(-math.pi, math.pi)
        pos[k + 1] = pos[k] + gap * np.array([math.cos(angle), math.sin(angle)])
    pos[150] = pos[151] + (10.0, 0.0)
    expected = world.robot_contacts(pos)
    got = robot_contacts_fast(world, pos)
    assert got == expected and len(expected) > 20
    assert list(got) == list(expected)                  # same insertion order, same points


def test_row_sums_equal_python_sum():
    rng = np.random.default_rng(7)
    n = 50
    rows = np.sort(rng.integers(0, n, 400))
    values = rng.uniform(0.0, 5000.0, size=(400, 2)) * rng.choice([1.0, 1e-9, 1e9], (400, 1))
    mask = rng.random(400) < 0.7
    slot = np.arange(400) - np.searchsorted(rows, rows)
    by_slot = [np.nonzero(slot == s)[0] for s in range(slot.max() + 1)]
    got = row_sums(values, rows, mask, by_slot, n)
    for i in range(n):
        heard = [values[e] for e in range(400) if rows[e] == i and mask[e]]
        for d in range(2):
            assert got[i, d] == sum(float(p[d]) for p in heard)


# --- large scenarios ----------------------------------------------------------------

def test_large_scenarios_are_valid_seeded_and_spaced():
    first = large_scenario(255, seed=11, zone_fraction=0.05, obstacles=4)
    again = large_scenario(255, seed=11, zone_fraction=0.05, obstacles=4)
    other = large_scenario(255, seed=12, zone_fraction=0.05, obstacles=4)
    assert first == dataclasses.replace(again, source=first.source)
    assert first.robots != other.robots
    pos = np.array([(r.x, r.y) for r in first.robots])
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 30.0 - 1e-3
    assert not PolygonSet(first.zones).contains(pos).any()
    area = sum((p[1][0] - p[0][0]) * (p[2][1] - p[1][1]) for p in first.zones)
    assert area >= 0.05 * first.arena.interior_area
    degree = np.asarray(first.adjacency).sum(axis=1)
    assert degree.min() >= 4 and degree.max() <= 6


@pytest.mark.parametrize('kind', ('knn', 'ring', 'complete'))
def test_large_scenario_adjacencies_pass_the_loader(kind):
    scenario = large_scenario(40, seed=1, adjacency=kind, k=4)
    a = np.asarray(scenario.adjacency)
    assert not np.diag(a).any()
    if kind == 'ring':
        assert np.all(a.sum(axis=1) == 4)


def test_large_scenario_dict_refuses_an_overfull_arena():
    with pytest.raises(ValueError, match='could place only'):
        large_scenario_dict(50, area_per_robot=300.0, min_spacing=30.0)
