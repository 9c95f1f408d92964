"""Tests of the random arena generator: fractions, constraints, determinism, files."""

from dataclasses import replace
import math

from consensus_agent.geometry import disc_overlaps_polygon
from consensus_agent.scenario_loader import load_scenario, scenario_from_dict, zone_fraction
from consensus_sim.cli import main
from consensus_sim.generator import (generate, generated_scenario, GeneratorError,
                                     GeneratorOptions, random_adjacency, scenario_name,
                                     to_yaml, write_scenario, zone_count)
import numpy as np
import pytest
import yaml

FRACTIONS = (0.03, 0.05, 0.10, 0.20)
SEEDS = range(25)
BASE = load_scenario('paper_defaults')


def boxes(polygons):
    """Return axis-aligned polygons as (x0, x1, y0, y1)."""
    out = []
    for poly in polygons:
        xs, ys = [p[0] for p in poly], [p[1] for p in poly]
        assert len(poly) == 4
        out.append((min(xs), max(xs), min(ys), max(ys)))
    return out


def overlap(a, b):
    """Return True when two boxes share interior points."""
    return a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]


def strongly_connected(adjacency):
    """Return True when every robot reaches every other over the links."""
    a = np.asarray(adjacency, dtype=bool)
    n = len(a)
    reach = a | np.eye(n, dtype=bool)
    for _ in range(n):
        reach = reach | ((reach.astype(int) @ reach.astype(int)) > 0)
    return bool(reach.all())


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_zone_fraction_is_met_over_many_seeds(fraction):
    for seed in SEEDS:
        scenario = scenario_from_dict(generate(seed, fraction))
        measured = zone_fraction(scenario)
        assert abs(measured - fraction) <= 0.0005, (seed, measured)     # +-0.05 points
        assert len(scenario.zones) == zone_count(fraction)


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_constraints_hold_over_many_seeds(fraction):
    o = GeneratorOptions()
    arena = BASE.arena
    keep = BASE.robot_radius + o.clearance
    for seed in SEEDS:
        s = generated_scenario(seed, fraction)
        assert s.n == 6 and s.adjacency == BASE.adjacency
        assert s.motion == BASE.motion and s.arena == BASE.arena
        assert s.consensus == replace(BASE.consensus, step_max=2500)
        zones, obstacles = boxes(s.zones), boxes(s.obstacles)
        assert len(obstacles) == 2
        for b in obstacles:
            side = (b[1] - b[0], b[3] - b[2])
            assert all(19 <= d <= 61 for d in side), side
            assert b[0] >= arena.x_min + 30 and b[1] <= arena.x_max - 30
            assert b[2] >= arena.y_min + 30 and b[3] <= arena.y_max - 30
        for i, a in enumerate(zones):
            assert arena.x_min <= a[0] < a[1] <= arena.x_max
            assert arena.y_min <= a[2] < a[3] <= arena.y_max
            assert all(40 <= d <= 300 for d in (a[1] - a[0], a[3] - a[2]))
            assert all(a == b or not overlap(a, b) for b in zones)
            assert not any(overlap(a, b) for b in obstacles)
        for i, r in enumerate(s.robots):
            assert arena.x_min + keep <= r.x <= arena.x_max - keep
            assert arena.y_min + keep <= r.y <= arena.y_max - keep
            for poly in s.zones + s.obstacles:
                assert not disc_overlaps_polygon(r.x, r.y, keep, poly), (seed, i)
            for other in s.robots[:i]:
                assert math.hypot(r.x - other.x, r.y - other.y) >= o.min_spacing
            assert -math.pi <= r.heading <= math.pi


def test_same_seed_same_arena_and_fractions_share_robots_and_obstacles():
    assert generate(5, 0.05) == generate(5, 0.05)
    assert generate(5, 0.05) != generate(6, 0.05)
    a, b = generated_scenario(5, 0.03), generated_scenario(5, 0.10)
    assert a.robots == b.robots and a.obstacles == b.obstacles
    assert a.zones != b.zones
    assert a.name == scenario_name(5, 0.03) == 'arena_s5_z0300'
    assert b.name == 'arena_s5_z1000'
    assert a.seed == 5


def test_random_adjacency_stays_strongly_connected():
    for seed in range(30):
        for p in (0.2, 0.5, 0.9):
            data = generate(seed, 0.05, adjacency='random', link_probability=p)
            adjacency = data['communication']['adjacency']
            assert strongly_connected(adjacency)
            assert all(adjacency[i][i] == 0 for i in range(6))
            scenario_from_dict(data)
    rng = np.random.default_rng(0)
    matrix = random_adjacency(rng, 12, 0.15)
    assert strongly_connected(matrix) and len(matrix) == 12
    assert generate(1, 0.05, adjacency='random') != generate(1, 0.05)


def test_other_robot_counts_need_a_random_graph():
    s = generated_scenario(2, 0.05, robots=9, adjacency='random')
    assert s.n == 9
    with pytest.raises(GeneratorError, match='a1 is for 6 robots'):
        generate(2, 0.05, robots=9)


def test_no_zones_and_no_obstacles():
    s = generated_scenario(3, 0.0, obstacles=0)
    assert s.zones == () and s.obstacles == () and zone_fraction(s) == 0.0


@pytest.mark.parametrize('changes, message', [
    ({'adjacency': 'ring'}, 'adjacency'), ({'robots': 1}, 'robots'),
    ({'obstacles': -1}, 'obstacles'), ({'zone_side': (50.0, 10.0)}, 'zone_side'),
    ({'link_probability': 0.0}, 'link_probability'), ({'zones': 0}, 'zones'),
])
def test_bad_options_raise(changes, message):
    with pytest.raises(GeneratorError, match=message):
        generate(0, 0.05, **changes)


def test_impossible_arenas_raise():
    with pytest.raises(GeneratorError, match='fraction'):
        generate(0, 0.7)
    with pytest.raises(GeneratorError, match='seed'):
        generate(-1, 0.05)
    with pytest.raises(GeneratorError, match='zones'):
        generate(0, 0.2, zones=2, zone_side=(40.0, 60.0), attempts=5)
    with pytest.raises(GeneratorError, match='robots'):
        generate(0, 0.05, min_spacing=2000.0, attempts=2)


@pytest.mark.parametrize('seed, fraction, changes', [
    (0, 0.03, {}), (11, 0.10, {'adjacency': 'random'}), (4, 0.2, {'obstacles': 5})])
def test_written_scenarios_reload_to_the_same_scenario(tmp_path, seed, fraction, changes):
    data = generate(seed, fraction, **changes)
    path = write_scenario(data, tmp_path / 'sub' / f'{data["name"]}.yaml')
    assert path.read_text().startswith('# A random arena')
    assert yaml.safe_load(to_yaml(data)) == data
    loaded = load_scenario(path)
    direct = scenario_from_dict(data, str(path))
    assert loaded == direct
    assert replace(loaded, source='') == replace(generated_scenario(seed, fraction, **changes),
                                                 source='')


def test_a_written_arena_runs_alone(tmp_path, capsys):
    assert main(['generate', '--seed', '7', '--count', '2', '--zones', '0.05',
                 '--out', str(tmp_path)]) == 0
    written = capsys.readouterr().out.split()
    assert [p.rsplit('/', 1)[-1] for p in written] == ['arena_s7_z0500.yaml',
                                                       'arena_s8_z0500.yaml']
    assert main(['validate', written[0]]) == 0
    assert '5.0' in capsys.readouterr().out
    assert main(['run', written[0], '--behaviour', 'history_backtrack', '--steps', '40']) == 0
    assert 'consensus' in capsys.readouterr().out


def test_generate_refuses_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(['generate', '--zones', '0.9', '--out', str(tmp_path)])
    assert info.value.code == 2
    assert main(['generate', '--zones', '0.05', '--obstacles', '400', '--out',
                 str(tmp_path)]) == 2
    assert 'obstacles' in capsys.readouterr().err
