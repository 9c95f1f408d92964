"""
The compiled laser kernel equals the numpy laser to the bit, and whole runs with it.

:mod:`consensus_sim.kernels` is optional (numba); these tests skip without it
unless ``CONSENSUS_REQUIRE_NUMBA=1`` (as ``scripts/test.sh`` sets), where they
fail instead.
"""

from dataclasses import replace
import math
import os

from consensus_agent import compiled
from consensus_agent.behaviours import BEHAVIOURS
from consensus_agent.model import limit_command, step, UnicycleState
from consensus_agent.scenario import LaserParams, MotionLimits
from consensus_agent.scenario_loader import list_scenarios, load_scenario
from consensus_sim import kernels
from consensus_sim.batch import simulate
from consensus_sim.contacts import apply_solid, ContactSolver
from consensus_sim.culling import SubsetLaser
from consensus_sim.generator import generated_scenario
from consensus_sim.large import large_scenario
from consensus_sim.world import cast_segments, World
import numpy as np
import pytest

if not kernels.compiled_available():
    if os.environ.get('CONSENSUS_REQUIRE_NUMBA') == '1':
        raise RuntimeError('CONSENSUS_REQUIRE_NUMBA=1 but numba does not import')
    pytest.skip('numba is not installed (the "fast" extra)', allow_module_level=True)


def _random_poses(scenario, rng, n):
    """Return n poses inside the arena, some touching walls or each other."""
    a = scenario.arena
    x = rng.uniform(a.x_min, a.x_max, n)
    y = rng.uniform(a.y_min, a.y_max, n)
    x[0] = a.x_min + scenario.robot_radius          # against a wall
    if n > 2:                                       # two robots touching
        x[2], y[2] = x[1] + 2.0 * scenario.robot_radius, y[1]
    phi = rng.uniform(-math.pi, math.pi, n)
    phi[-1] = 0.0                                   # beams exactly along the axes
    return np.column_stack([x, y, phi])


def _both(scenario, poses, rear=False):
    world = World(scenario)
    pos, phi = poses[:, 0:2].copy(), poses[:, 2].copy()
    idx = np.arange(len(poses))
    plain = SubsetLaser(world, compiled=False).scan(idx, pos, phi, rear=rear)
    fast = SubsetLaser(world, compiled=True).scan(idx, pos, phi, rear=rear)
    return plain, fast


def _triangle_scenario():
    """Return a shipped arena with an oblique (triangular) obstacle and a mounted laser."""
    base = load_scenario('paper_set1_5pct')
    a = base.arena
    cx, cy = (a.x_min + a.x_max) / 2.0, (a.y_min + a.y_max) / 2.0
    triangle = ((cx, cy), (cx + 40.0, cy + 13.0), (cx + 7.0, cy + 35.0))
    laser = replace(base.laser, mount=(3.0, -1.0, 0.1))
    return replace(base, obstacles=base.obstacles + (triangle,), laser=laser)


SCENARIOS = [load_scenario(name) for name in list_scenarios()]


@pytest.mark.parametrize('scenario', SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_the_kernel_equals_numpy_to_the_bit_on_every_shipped_scenario(scenario):
    rng = np.random.default_rng(7)
    start = np.array([(r.x, r.y, r.heading) for r in scenario.robots])
    for poses in (start, _random_poses(scenario, rng, scenario.n),
                  _random_poses(scenario, rng, 12)):
        for rear in (False, True):
            plain, fast = _both(scenario, poses, rear)
            assert plain.shape == fast.shape
            np.testing.assert_array_equal(fast, plain)
            assert np.isfinite(plain).any()          # the scans did see something


@pytest.mark.parametrize('seed', range(6))
def test_the_kernel_equals_numpy_on_generated_arenas_and_oblique_edges(seed):
    rng = np.random.default_rng(seed)
    for scenario in (generated_scenario(seed, 0.10), _triangle_scenario()):
        plain, fast = _both(scenario, _random_poses(scenario, rng, 20))
        np.testing.assert_array_equal(fast, plain)
    world = World(_triangle_scenario())
    assert len(world._oblique) == 3                  # the oblique loop did run


@pytest.mark.parametrize('scenario', [_triangle_scenario(),
                                      generated_scenario(5, 0.10, robots=60, adjacency='random')],
                         ids=['oblique edges and a mount', 'a culled fleet'])
def test_one_robots_scan_at_a_time_equals_the_numpy_scan_of_all(scenario):
    rng = np.random.default_rng(3)
    world = World(scenario)
    poses = _random_poses(scenario, rng, scenario.n)
    pos, phi = poses[:, 0:2].copy(), poses[:, 2].copy()
    for rear in (False, True):
        plain = SubsetLaser(world, compiled=False).scan(np.arange(scenario.n), pos, phi, rear)
        one = SubsetLaser(world, compiled=True).scanner(pos, phi, rear)
        for k in rng.permutation(scenario.n):
            np.testing.assert_array_equal(one(k), plain[k])


def _culled_fleet(laser):
    """Return 120 robots (culled), a triangular obstacle among them and ``laser``."""
    scenario = large_scenario(120, seed=4, obstacles=3, area_per_robot=6000.0,
                              min_spacing=11.0)
    a = scenario.arena
    cx, cy = (a.x_min + a.x_max) / 2.0, (a.y_min + a.y_max) / 2.0
    triangle = ((cx, cy), (cx + 90.0, cy + 17.0), (cx + 31.0, cy + 83.0))
    return replace(scenario, obstacles=scenario.obstacles + (triangle,), laser=laser)


@pytest.mark.parametrize('laser', [LaserParams(), LaserParams(beams=9, fov=math.pi),
                                   LaserParams(beams=73, fov=2.0 * math.pi),
                                   LaserParams(mount=(4.0, -1.0, 0.2), range_max=120.0)],
                         ids=['default', '9 beams', '360 deg', 'mounted, short range'])
def test_the_culled_kernel_equals_the_brute_force_scan_and_the_culled_numpy_one(laser):
    scenario = _culled_fleet(laser)
    world = World(scenario)
    rng = np.random.default_rng(11)
    pos = np.array([(r.x, r.y) for r in scenario.robots])
    pos[1] = pos[0] + (7.0, 0.0)                    # rays from inside another disc
    pos[3] = pos[2] + (3.0, 1.0)
    phi = rng.uniform(-math.pi, math.pi, scenario.n)
    phi[5] = 0.0
    n = scenario.n
    assert SubsetLaser(world)._culled(n)
    reference = world.scan(np.column_stack([pos, phi]))     # every edge, every disc
    for rear in (False, True):
        fast = SubsetLaser(world, compiled=True)
        plain = SubsetLaser(world, compiled=False).scan(np.arange(n), pos, phi, rear)
        got = fast.scan(np.arange(n), pos, phi, rear)
        np.testing.assert_array_equal(got, plain)
        if not rear:
            np.testing.assert_array_equal(got, reference)
        some = np.sort(rng.choice(n, size=n // 3, replace=False))
        np.testing.assert_array_equal(fast.scan(some, pos, phi, rear), plain[some])
        one = fast.scanner(pos, phi, rear)
        for k in rng.permutation(n)[:30]:
            np.testing.assert_array_equal(one(k), plain[k])
    finite = np.isfinite(reference)
    assert finite.sum() > n and not finite.all()   # near things seen, far ones culled


def test_worlds_cast_together_see_only_their_own_edges_and_robots():
    # Two arenas in the same coordinates (their robots overlap): cast in one
    # call with spans, each scan must be its own arena's, bit for bit.
    rng = np.random.default_rng(11)
    worlds = [World(generated_scenario(seed, 0.05)) for seed in (0, 1)]
    lasers = [SubsetLaser(w, compiled=True) for w in worlds]
    pos = [rng.uniform(100.0, 700.0, (w.scenario.n, 2)) for w in worlds]
    phi = [rng.uniform(-math.pi, math.pi, w.scenario.n) for w in worlds]
    edges, spans = kernels.joined_scan_edges([laser._edges for laser in lasers])
    all_pos, all_phi = np.concatenate(pos), np.concatenate(phi)
    n0 = len(pos[0])
    rows = np.arange(len(all_pos), dtype=np.int64)
    own = np.array([list(spans[0]) + [0, n0]] * n0
                   + [list(spans[1]) + [n0, len(all_pos)]] * (len(all_pos) - n0), dtype=np.int64)
    beams = all_phi[:, None] + worlds[0].angles[None, :]
    scanners = np.column_stack([all_pos, all_phi])
    settings = lasers[0]._settings(n0)
    got = kernels.cast_scan(scanners, rows, np.cos(beams), np.sin(beams), edges, all_pos,
                            settings, own)
    alone = np.concatenate([laser.scan(np.arange(len(p)), p, h)
                            for laser, p, h in zip(lasers, pos, phi)])
    np.testing.assert_array_equal(got, alone)
    # Without the spans every scan meets both arenas: the spans are what keeps them apart.
    mixed = kernels.cast_scan(scanners, rows, np.cos(beams), np.sin(beams), edges, all_pos,
                              settings)
    assert (mixed < alone).sum() > 50


def test_the_compiled_beam_directions_are_numpys_cos_and_sin_to_the_bit():
    # Headings of every size and sign, signed zeros and multiples of pi among
    # them, and the shipped laser's beams and a random fan: the kernel's sum
    # and its sincos must give numpy's cos(h + a) and sin(h + a) exactly.
    rng = np.random.default_rng(5)
    headings = np.concatenate([
        rng.uniform(-math.pi, math.pi, 400), rng.uniform(-1e4, 1e4, 100),
        [0.0, -0.0, math.pi, -math.pi, math.pi / 2.0, 2.0 * math.pi, 1e-300, -1e-17]])
    for angles in (World(load_scenario('paper_set1_5pct')).angles,
                   np.concatenate([[0.0, -0.0], rng.uniform(-4.0, 4.0, 90)])):
        cos_b, sin_b = kernels.beam_directions(headings, angles)
        beams = headings[:, None] + angles[None, :]
        assert cos_b.shape == sin_b.shape == beams.shape
        np.testing.assert_array_equal(cos_b, np.cos(beams))
        np.testing.assert_array_equal(sin_b, np.sin(beams))
        # assert_array_equal takes -0.0 for 0.0; a ray's sign of zero matters.
        assert np.array_equal(np.signbit(sin_b), np.signbit(np.sin(beams)))
        assert np.array_equal(np.signbit(cos_b), np.signbit(np.cos(beams)))
    empty = kernels.beam_directions(np.zeros(0), angles)
    assert empty[0].shape == empty[1].shape == (0, len(angles))


def test_the_compiled_hold_search_equals_numpys_on_random_rings():
    # Rings of every fill (k below and above the ring's length), links open
    # and closed at random, limits before, among and after the stamps.
    from consensus_sim.vectorised import hold_slots
    rng = np.random.default_rng(9)
    outcomes = set()
    for case in range(300):
        ring, links = int(rng.integers(1, 12)), int(rng.integers(0, 40))
        k = int(rng.integers(1, 3 * ring + 2))
        stamps = np.zeros(ring)
        for back in range(1, min(k, ring) + 1):     # the steps written, slot by slot
            stamps[(k - back) % ring] = (k - back) * 0.2
        ring_open = rng.random((ring, links)) < rng.uniform(0.0, 1.0)
        limit = (k - 1) * 0.2 - rng.uniform(-0.1, ring * 0.25, links)
        plain = hold_slots(ring_open, stamps, limit, k)
        fast = kernels.hold_slots(ring_open, stamps, limit, k)
        np.testing.assert_array_equal(fast[0], plain[0])
        np.testing.assert_array_equal(fast[1], plain[1])
        outcomes.update(plain[0].tolist())
    assert outcomes == {True, False}


def test_the_kernel_equals_cast_segments_on_random_segments():
    rng = np.random.default_rng(3)
    segments = rng.uniform(-50.0, 50.0, (40, 4))
    origins = rng.uniform(-60.0, 60.0, (9, 2))
    beams = rng.uniform(-math.pi, math.pi, (9, 64))
    beams[0, :4] = (0.0, math.pi / 2.0, math.pi, -math.pi / 2.0)
    directions = np.stack([np.cos(beams), np.sin(beams)], axis=-1)
    expected = cast_segments(origins, directions, segments)
    edges = kernels.scan_edges(np.zeros((0, 3)), np.zeros((0, 3)), segments)
    scanners = np.column_stack([origins, np.zeros(9)])
    got = kernels.cast_scan(scanners, np.arange(9), np.cos(beams), np.sin(beams), edges,
                            origins, kernels.cast_settings(0.0, math.inf))
    assert np.isfinite(expected).sum() > 100
    np.testing.assert_array_equal(got, expected)


def test_a_range_beyond_range_max_is_inf_and_the_own_disc_is_not_seen():
    scenario = load_scenario('paper_set1_5pct')
    world = World(scenario)
    pos = np.array([[100.0, 100.0], [120.0, 100.0]])
    ranges = SubsetLaser(world, compiled=True).scan(np.arange(2), pos, np.zeros(2))
    ahead = int(np.argmin(np.abs(world.angles)))
    assert ranges[0, ahead] == pytest.approx(20.0 - scenario.robot_radius)
    assert np.all(ranges[ranges < np.inf] <= scenario.laser.range_max)
    assert np.isinf(ranges).any()


def _crowded_step(scenario, rng, n):
    """Return (states, v_next, omega_next, proposed) of n robots, many close to something."""
    a, r = scenario.arena, scenario.robot_radius
    x = rng.uniform(a.x_min + r, a.x_max - r, n)
    y = rng.uniform(a.y_min + r, a.y_max - r, n)
    for k in range(1, n, 3):            # a neighbour nearly touching
        angle = rng.uniform(-math.pi, math.pi)
        gap = rng.choice([0.0, 1e-10, rng.uniform(0.0, 3.0)])
        x[k] = x[k - 1] + (2.0 * r + gap) * math.cos(angle)
        y[k] = y[k - 1] + (2.0 * r + gap) * math.sin(angle)
    x[0] = a.x_min + r + rng.choice([0.0, rng.uniform(0.0, 2.0)])     # at a wall
    phi = rng.uniform(-math.pi, math.pi, n)
    v_max = scenario.motion.v_max
    v0 = rng.choice([0.0, 1.0, -1.0], n) * rng.uniform(0.0, v_max, n)
    v1 = np.clip(v0 + rng.uniform(-0.5, 0.5, n) * v_max, -v_max, v_max)
    omega = rng.choice([0.0, 1e-4, 1.0], n) * rng.uniform(-2.0, 2.0, n)
    states = np.column_stack([x, y, phi, v0, np.zeros(n)])
    proposed = np.array([step(UnicycleState(*row), v, w, scenario.step_s).as_tuple()
                         for row, v, w in zip(states, v1, omega)])
    return states, v1, omega, proposed


def test_the_compiled_broad_phase_gives_numpys_pairs_in_numpys_order():
    from consensus_sim.contacts import Motion
    rng = np.random.default_rng(29)
    seen = {'robot': 0, 'static': 0, 'at rest': 0}
    for case in range(300):
        scenario = (load_scenario('paper_set1_5pct'), generated_scenario(case % 7, 0.05))[case % 2]
        solver = ContactSolver(World(scenario), compiled=False)
        n = int(rng.integers(1, 16))
        states, v1, omega, _ = _crowded_step(scenario, rng, n)
        if case % 10 == 0:                       # everybody at rest: no candidates at all
            states[:, 3], v1 = 0.0, np.zeros(n)
        motion = Motion.from_states(states, v1, omega, scenario.step_s)
        robot, static = kernels.broad_phase(motion.x0, motion.y0, motion.reach(),
                                            tuple(np.ascontiguousarray(a[0])
                                                  for a in solver._edges),
                                            solver.radius, solver.touch)
        for got, want in ((robot, solver._robot_pairs(motion)),
                          (static, solver._static_pairs(motion))):
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        seen['robot'] += len(robot[0])
        seen['static'] += len(static[0])
        seen['at rest'] += not motion.reach().any()
    assert min(seen.values()) > 20, seen


def test_the_compiled_broad_phase_gives_the_grids_pairs_for_large_fleets():
    from consensus_sim.contacts import Motion
    rng = np.random.default_rng(31)
    scenario = large_scenario(200, seed=6, area_per_robot=3000.0, min_spacing=10.0)
    solver = ContactSolver(World(scenario), compiled=False)
    edges = tuple(np.ascontiguousarray(a[0]) for a in solver._edges)
    pairs = 0
    for case in range(40):
        n = int(rng.integers(49, 200))
        states, v1, omega, _ = _crowded_step(scenario, rng, n)
        motion = Motion.from_states(states, v1, omega, scenario.step_s)
        robot, static = kernels.broad_phase(motion.x0, motion.y0, motion.reach(), edges,
                                            solver.radius, solver.touch)
        want = solver._robot_pairs(motion)          # the grid's candidates
        np.testing.assert_array_equal(robot[0], want[0])
        np.testing.assert_array_equal(robot[1], want[1])
        assert np.all(np.diff(robot[0] * n + robot[1]) > 0)      # np.triu_indices' order
        np.testing.assert_array_equal(static[0], solver._static_pairs(motion)[0])
        pairs += len(robot[0])
    assert pairs > 200


def test_the_compiled_contact_search_equals_numpy_on_crowded_steps():
    rng = np.random.default_rng(17)
    seen = {'contacts': 0, 'stopped': 0}
    for case in range(300):
        scenario = (load_scenario('paper_set1_5pct'), generated_scenario(case % 7, 0.05))[case % 2]
        world = World(scenario)
        states, v1, omega, proposed = _crowded_step(scenario, rng, int(rng.integers(2, 14)))
        plain = apply_solid(ContactSolver(world, compiled=False), states, v1, omega, proposed,
                            scenario.step_s)
        fast = apply_solid(ContactSolver(world, compiled=True), states, v1, omega, proposed,
                           scenario.step_s)
        np.testing.assert_array_equal(fast[0], plain[0])            # the states after it
        np.testing.assert_array_equal(fast[2].stop, plain[2].stop)  # where each stopped
        assert fast[1].contacts == plain[1].contacts, case
        assert (fast[1].rounds, fast[1].fallbacks) == (plain[1].rounds, plain[1].fallbacks)
        seen['contacts'] += len(plain[1].contacts)
        seen['stopped'] += int(np.sum(plain[2].stop < 1.0))
    assert seen['contacts'] > 50 and seen['stopped'] > 50, seen     # the search did work


def test_the_compiled_plant_equals_limit_command_and_step():
    rng = np.random.default_rng(23)
    seen = {'series': 0, 'closed': 0, 'halted': 0, 'not finite': 0, 'clamped': 0, 'wrapped': 0}
    for case in range(400):
        limits = MotionLimits(v_max=float(rng.uniform(0.2, 12.0)),
                              v_min=-float(rng.uniform(0.0, 12.0)),
                              accel=float(rng.uniform(0.05, 3.0)),
                              decel=float(rng.uniform(0.05, 13.0)),
                              omega_max=float(rng.uniform(0.1, 3.0)))
        period = float(rng.choice([0.2, 0.1, 0.05, 1.0 / 30.0]))
        n = int(rng.integers(1, 30))
        states = np.column_stack([rng.uniform(-500, 500, n), rng.uniform(-500, 500, n),
                                  rng.uniform(-math.pi, math.pi, n),
                                  rng.uniform(limits.v_min, limits.v_max, n),
                                  rng.uniform(-limits.omega_max, limits.omega_max, n)])
        commands = np.column_stack([rng.uniform(-15, 15, n), rng.uniform(-4, 4, n)])
        commands[rng.random(n) < 0.3, 1] = rng.uniform(-1e-3, 1e-3) / period   # the series
        commands[rng.random(n) < 0.05, 0] = np.nan
        states[rng.random(n) < 0.2, 2] = rng.choice([math.pi, -math.pi, 3.14159, -3.14159])
        halt = rng.random(n) < 0.1
        v, omega, proposed = kernels.plant(states, commands, halt, limits, period)
        for i in range(n):
            state = UnicycleState(*states[i])
            want = (0.0, 0.0) if halt[i] else limit_command(state, *commands[i], limits, period)
            expected = step(state, *want, period).as_tuple()
            assert (v[i], omega[i]) == want, case
            assert tuple(proposed[i]) == expected, case
            seen['halted'] += bool(halt[i])
            seen['not finite'] += bool(not halt[i] and np.isnan(commands[i, 0]))
            seen['clamped'] += bool(not halt[i] and want[0] != commands[i, 0])
            seen['series' if abs(want[1] * period) < 1e-3 else 'closed'] += 1
            seen['wrapped'] += abs(states[i, 2] + want[1] * period) >= math.pi
    assert min(seen.values()) > 20, seen          # every branch was taken


@pytest.mark.slow
def test_a_run_with_many_contacts_is_equal_with_and_without_the_kernels(monkeypatch):
    scenario = generated_scenario(0, 0.05)
    runs = {}
    for choice in ('numpy', 'numba'):
        monkeypatch.setenv(kernels.ENV, choice)
        runs[choice] = simulate(scenario, 'backtracking')
    plain, fast = runs['numpy'], runs['numba']
    assert len(plain.extra['contact_events']) > 10                   # robots did touch
    np.testing.assert_array_equal(fast.modes, plain.modes)
    np.testing.assert_array_equal(fast.states, plain.states)
    assert fast.extra['contact_events'] == plain.extra['contact_events']
    assert fast.outcome == plain.outcome


@pytest.mark.slow
@pytest.mark.parametrize('behaviour', BEHAVIOURS)
def test_whole_runs_are_equal_with_and_without_the_kernel(behaviour, monkeypatch):
    for scenario in (load_scenario('paper_set1_5pct'), generated_scenario(11, 0.10)):
        monkeypatch.setenv(kernels.ENV, 'numpy')
        plain = simulate(scenario, behaviour, steps=400)
        monkeypatch.setenv(kernels.ENV, 'numba')
        fast = simulate(scenario, behaviour, steps=400)
        np.testing.assert_array_equal(fast.modes, plain.modes)
        np.testing.assert_array_equal(fast.states, plain.states)
        assert fast.outcome == plain.outcome


@pytest.mark.slow
@pytest.mark.parametrize('behaviour', ['backtracking', 'history_backtrack'])
def test_large_fleets_run_the_same_with_and_without_the_kernels(behaviour, monkeypatch):
    # Above the brute-force threshold: the culled laser kernel, the sweep broad
    # phase, avoid_rows, the plant and the zone kernel, on both simulator paths.
    from consensus_sim.vectorised import simulate_vectorised
    scenario = large_scenario(60, seed=4, zone_fraction=0.05, obstacles=2,
                              area_per_robot=8000.0, min_spacing=15.0)
    for run in (simulate, simulate_vectorised):
        monkeypatch.setenv(kernels.ENV, 'numpy')
        plain = run(scenario, behaviour, steps=300, early_stop=False)
        monkeypatch.setenv(kernels.ENV, 'numba')
        fast = run(scenario, behaviour, steps=300, early_stop=False)
        np.testing.assert_array_equal(fast.modes, plain.modes)
        np.testing.assert_array_equal(fast.states, plain.states)
        assert plain.extra['contact_events']                         # the contact rule acted
        assert fast.extra['contact_events'] == plain.extra['contact_events']
        assert fast.outcome == plain.outcome


def test_the_choice_of_kernels_is_checked(monkeypatch):
    monkeypatch.setenv(kernels.ENV, 'numpy')
    assert not kernels.use_compiled()
    assert kernels.describe() == 'numpy'
    assert SubsetLaser(World(load_scenario('paper_set1_5pct'))).compiled is False
    monkeypatch.setenv(kernels.ENV, 'auto')
    assert kernels.use_compiled()
    assert kernels.describe().startswith('numba ')
    monkeypatch.setenv(kernels.ENV, 'fortran')
    with pytest.raises(ValueError, match='CONSENSUS_KERNELS=.fortran.*auto, numba, numpy'):
        kernels.use_compiled()
    monkeypatch.setitem(compiled._auto, 'compiled', True)
    monkeypatch.setenv(kernels.ENV, 'auto')
    compiled.set_auto(False)            # what a robot's agent node does
    assert not kernels.use_compiled()
    monkeypatch.setenv(kernels.ENV, 'numba')
    assert kernels.use_compiled()       # an explicit choice still decides
    compiled.set_auto(True)
    monkeypatch.setattr(compiled, 'compiled_available', lambda: False)
    monkeypatch.setenv(kernels.ENV, 'numba')
    with pytest.raises(RuntimeError, match='numba is not installed'):
        kernels.use_compiled()
    monkeypatch.setenv(kernels.ENV, 'auto')
    assert not kernels.use_compiled()
