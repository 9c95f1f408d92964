"""Tests of the simulated world: ray casting, the laser, walls and contacts."""

import math

from consensus_agent.laser import beam_angles, LazyScan
from consensus_agent.scenario import Arena
from consensus_agent.scenario import ConsensusParams
from consensus_agent.scenario import LaserParams
from consensus_agent.scenario import MotionLimits
from consensus_agent.scenario import Robot
from consensus_agent.scenario import Scenario
from consensus_agent.scenario import Units
from consensus_agent.scenario_loader import load_scenario
from consensus_sim.bases import Bases
from consensus_sim.world import cast_discs, cast_segments, World
import numpy as np
import pytest

RADIUS = 5.0
X_MIN, X_MAX, Y_MIN, Y_MAX = 10.0, 390.0, 12.0, 288.0
OBSTACLE = (250.0, 280.0, 180.0, 210.0)      # x0, x1, y0, y1


def _box(x0, x1, y0, y1):
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def _scenario(starts=((40.0, 40.0), (360.0, 60.0), (200.0, 260.0)), obstacles=True,
              laser=None):
    n = len(starts)
    return Scenario(
        name='synthetic',
        source='test',
        units=Units(length='px', metres_per_unit=0.001, step_s=0.2),
        arena=Arena(width=400.0, height=300.0, x_min=X_MIN, x_max=X_MAX,
                    y_min=Y_MIN, y_max=Y_MAX),
        robots=tuple(Robot(id=i + 1, x=x, y=y, heading=0.0)
                     for i, (x, y) in enumerate(starts)),
        robot_radius=RADIUS,
        adjacency=tuple(tuple(int(i != j) for j in range(n)) for i in range(n)),
        link_delay_s=tuple(tuple(0.0 for _ in range(n)) for _ in range(n)),
        zones=(_box(60.0, 130.0, 150.0, 220.0),),
        obstacles=(_box(*OBSTACLE),) if obstacles else (),
        motion=MotionLimits(v_max=10.0, v_min=-10.0, accel=2.5, decel=12.5,
                            omega_max=1.0),
        consensus=ConsensusParams(ccr=20.0, step_min=10, step_max=100, b1=5, b2=10,
                                  phi_b=math.radians(45.0)),
        laser=laser if laser is not None else LaserParams(),
    )


def _dirs(*angles_per_robot):
    """Return (n, b, 2) unit vectors from per-robot lists of angles."""
    a = np.asarray(angles_per_robot, dtype=float)
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


# -- beam_angles --------------------------------------------------------------

def test_beam_angles_count_and_endpoints():
    angles = beam_angles(181, math.pi)
    assert angles.shape == (181,)
    assert angles[0] == pytest.approx(-math.pi / 2.0)
    assert angles[-1] == pytest.approx(math.pi / 2.0)
    assert angles[90] == 0.0
    np.testing.assert_allclose(np.diff(angles), math.radians(1.0))
    np.testing.assert_allclose(beam_angles(5, math.pi),
                               [-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2])
    np.testing.assert_allclose(beam_angles(2, 1.0), [-0.5, 0.5])


@pytest.mark.parametrize('beams', [1, 0, -3])
def test_beam_angles_needs_two(beams):
    with pytest.raises(ValueError):
        beam_angles(beams, math.pi)


# -- cast_segments ------------------------------------------------------------

def test_cast_segments_wall_at_known_distance():
    wall = np.array([[5.0, -1.0, 5.0, 1.0]])
    d = cast_segments(np.array([[0.0, 0.0]]), _dirs([0.0]), wall)
    assert d.shape == (1, 1)
    assert d[0, 0] == pytest.approx(5.0)
    # At an angle: the ray meets x = 5 at 5 / cos(theta) while |y| <= 1.
    theta = math.atan2(0.9, 5.0)
    d = cast_segments(np.array([[0.0, 0.0]]), _dirs([theta, -theta, 0.3]), wall)
    np.testing.assert_allclose(d[0, :2], 5.0 / math.cos(theta))
    assert d[0, 2] == math.inf                      # passes above the segment


def test_cast_segments_parallel_rays_miss():
    segment = np.array([[0.0, 1.0, 10.0, 1.0]])
    d = cast_segments(np.array([[0.0, 0.0], [-5.0, 3.0]]),
                      _dirs([0.0, math.pi], [0.0, math.pi]), segment)
    assert np.all(np.isinf(d))


def test_cast_segments_endpoints_hit():
    origin = np.array([[0.0, 0.0]])
    d = cast_segments(origin, _dirs([0.0]), np.array([[5.0, 0.0, 5.0, 3.0],
                                                     [6.0, -3.0, 6.0, 0.0]]))
    assert d[0, 0] == pytest.approx(5.0)
    # Each endpoint on its own.
    assert cast_segments(origin, _dirs([0.0]), np.array([[6.0, -3.0, 6.0, 0.0]]))[0, 0] == \
        pytest.approx(6.0)
    assert cast_segments(origin, _dirs([0.0]), np.array([[5.0, 1e-6, 5.0, 3.0]]))[0, 0] == \
        math.inf


def test_cast_segments_behind_is_not_seen():
    d = cast_segments(np.array([[0.0, 0.0]]), _dirs([0.0]), np.array([[-5.0, -1.0, -5.0, 1.0]]))
    assert d[0, 0] == math.inf


def test_cast_segments_from_inside_a_box_hits_near_wall():
    edges = np.array([[0.0, 0.0, 10.0, 0.0], [10.0, 0.0, 10.0, 10.0],
                      [10.0, 10.0, 0.0, 10.0], [0.0, 10.0, 0.0, 0.0]])
    d = cast_segments(np.array([[2.0, 3.0]]),
                      _dirs([math.pi, 0.0, math.pi / 2, -math.pi / 2, math.pi / 4]), edges)
    np.testing.assert_allclose(d[0], [2.0, 8.0, 7.0, 3.0, 7.0 * math.sqrt(2.0)])


def test_cast_segments_several_robots_and_no_segments():
    edges = np.array([[10.0, -100.0, 10.0, 100.0]])
    origins = np.array([[0.0, 0.0], [4.0, 50.0], [20.0, 0.0]])
    d = cast_segments(origins, _dirs([0.0, math.pi], [0.0, 0.5], [math.pi, 0.0]), edges)
    assert d.shape == (3, 2)
    np.testing.assert_allclose(d[0], [10.0, math.inf])
    np.testing.assert_allclose(d[1], [6.0, 6.0 / math.cos(0.5)])
    np.testing.assert_allclose(d[2], [10.0, math.inf])
    empty = cast_segments(origins, _dirs([0.0], [0.0], [0.0]), np.zeros((0, 4)))
    assert empty.shape == (3, 1) and np.all(np.isinf(empty))


# -- cast_discs ---------------------------------------------------------------

def test_cast_discs_centre_line():
    centres = np.array([[0.0, 0.0], [10.0, 0.0]])
    d = cast_discs(centres, _dirs([0.0], [math.pi]), centres, 2.0)
    np.testing.assert_allclose(d, [[8.0], [8.0]])


def test_cast_discs_offset_hit_and_miss():
    centres = np.array([[0.0, 0.0], [10.0, 0.0]])
    hit = math.asin(0.15)        # passes 1.5 from the centre: inside radius 2
    miss = math.asin(0.25)       # passes 2.5 from the centre
    d = cast_discs(centres, _dirs([hit, miss, -hit], [0.0, 0.0, 0.0]), centres, 2.0)
    expected = 10.0 * math.cos(hit) - math.sqrt(4.0 - 1.5 ** 2)
    assert d[0, 0] == pytest.approx(expected)
    assert d[0, 1] == math.inf
    assert d[0, 2] == pytest.approx(expected)


def test_cast_discs_behind_not_seen():
    centres = np.array([[0.0, 0.0], [10.0, 0.0]])
    d = cast_discs(centres, _dirs([math.pi, math.pi / 2], [0.0, -math.pi / 2]), centres, 2.0)
    assert np.all(np.isinf(d))


def test_cast_discs_own_disc_skipped():
    origins = np.array([[0.0, 0.0], [100.0, 100.0]])
    centres = np.array([[5.0, 0.0], [100.0, 100.0]])      # robot 0's own disc ahead of it
    dirs = _dirs([0.0], [0.0])
    assert cast_discs(origins, dirs, centres, 2.0)[0, 0] == math.inf
    assert cast_discs(origins, dirs, centres, 2.0, skip_own=False)[0, 0] == pytest.approx(3.0)


def test_cast_discs_nearest_of_several():
    centres = np.array([[0.0, 0.0], [30.0, 0.0], [12.0, 0.0], [50.0, 0.5]])
    d = cast_discs(centres, _dirs([0.0], [math.pi], [0.0], [math.pi]), centres, 1.0)
    # Robot 3 passes 0.5 from robot 1's centre: 20 - sqrt(1 - 0.25).
    np.testing.assert_allclose(d[:, 0], [11.0, 17.0, 17.0, 20.0 - math.sqrt(0.75)])


# -- World.scan ---------------------------------------------------------------

def test_scan_east_wall_and_range_limit():
    world = World(_scenario())
    mid = 90
    assert world.angles[mid] == 0.0
    ranges = world.scan(np.array([[100.0, 100.0, 0.0]]))
    assert ranges.shape == (1, 181)
    assert ranges[0, mid] == pytest.approx(X_MAX - 100.0)        # 290 < 300
    assert ranges[0, -1] == pytest.approx(Y_MAX - 100.0)         # +90 deg: north wall
    assert ranges[0, 0] == pytest.approx(100.0 - Y_MIN)          # -90 deg: south wall
    far = world.scan(np.array([[50.0, 100.0, 0.0]]))
    assert far[0, mid] == math.inf                               # 340 > range_max
    finite = far[np.isfinite(far)]
    assert finite.size and finite.max() <= world.range_max


def test_scan_follows_heading():
    world = World(_scenario())
    ranges = world.scan(np.array([[100.0, 100.0, math.pi / 2.0]]))
    assert ranges[0, 90] == pytest.approx(Y_MAX - 100.0)
    assert ranges[0, 180] == pytest.approx(100.0 - X_MIN)        # left of north is west
    ranges = world.scan(np.array([[100.0, 100.0, math.pi]]))
    assert ranges[0, 90] == pytest.approx(100.0 - X_MIN)


def test_scan_sees_obstacle():
    world = World(_scenario())
    ranges = world.scan(np.array([[200.0, 195.0, 0.0]]))
    assert ranges[0, 90] == pytest.approx(OBSTACLE[0] - 200.0)


def test_scan_sees_other_robot():
    world = World(_scenario(starts=((100.0, 100.0), (150.0, 100.0))))
    poses = np.array([[100.0, 100.0, 0.0], [150.0, 100.0, 0.0]])
    ranges = world.scan(poses)
    assert ranges.shape == (2, 181)
    assert ranges[0, 90] == pytest.approx(50.0 - RADIUS)
    assert ranges[1, 90] == pytest.approx(X_MAX - 150.0)         # robot 0 is behind
    # Robot 1 turned round sees robot 0.
    poses[1, 2] = math.pi
    assert world.scan(poses)[1, 90] == pytest.approx(50.0 - RADIUS)


def test_scan_single_robot_has_no_discs():
    world = World(_scenario(starts=((100.0, 100.0),)))
    assert world.scan(np.array([[100.0, 100.0, 0.0]]))[0, 90] == pytest.approx(290.0)


def test_scan_open_arena_from_config():
    scenario = load_scenario('open_arena')
    world = World(scenario)
    arena = scenario.arena
    x, y = 1200.0, 400.0
    ranges = world.scan(np.array([[x, y, 0.0]]))
    zero = int(np.argmin(np.abs(world.angles)))
    assert world.angles[zero] == pytest.approx(0.0)
    assert ranges[0, zero] == pytest.approx(arena.x_max - x)
    assert ranges[0, zero] < scenario.laser.range_max
    finite = ranges[np.isfinite(ranges)]
    assert finite.max() <= scenario.laser.range_max
    # Due west the wall is far beyond range: inf, never a clipped number.
    west = world.scan(np.array([[x, y, math.pi]]))
    assert west[0, zero] == math.inf


def test_scan_custom_laser():
    laser = LaserParams(beams=3, fov=math.pi / 2.0, range_max=50.0)
    world = World(_scenario(laser=laser))
    assert world.scan(np.array([[X_MAX - 30.0, 100.0, 0.0]]))[0] == \
        pytest.approx([30.0 * math.sqrt(2.0), 30.0, 30.0 * math.sqrt(2.0)])
    ranges = world.scan(np.array([[X_MAX - 40.0, 100.0, 0.0]]))
    np.testing.assert_allclose(ranges[0], [math.inf, 40.0, math.inf])     # 56.6 > 50
    ranges = world.scan(np.array([[X_MAX - 30.0, Y_MIN + 30.0, 0.0]]))
    # -45 deg points at the south-east corner, 30 * sqrt(2) away.
    assert ranges[0, 0] == pytest.approx(30.0 * math.sqrt(2.0))


# -- World.blocked ------------------------------------------------------------

@pytest.mark.parametrize('x, y, blocked', [
    (100.0, 100.0, False),
    (X_MIN + RADIUS - 0.1, 100.0, True),      # into the west wall
    (X_MIN + RADIUS, 100.0, False),           # touching is not blocked
    (X_MAX - RADIUS + 0.1, 100.0, True),
    (100.0, Y_MIN + RADIUS - 0.1, True),
    (100.0, Y_MAX - RADIUS + 0.1, True),
    (100.0, Y_MAX - RADIUS - 0.1, False),
    (265.0, 195.0, True),                     # centre inside the obstacle
    (247.0, 195.0, True),                     # 3 from its west face
    (244.0, 195.0, False),                    # 6 from it
    (265.0, 213.0, True),                     # 3 above its top face
    (247.0, 177.0, True),                     # sqrt(18) from its corner
    (246.0, 176.0, False),                    # sqrt(32) from it
])
def test_blocked(x, y, blocked):
    world = World(_scenario())
    assert bool(world.blocked(np.array([[x, y]]))[0]) is blocked


def test_blocked_vectorised_and_without_obstacles():
    pos = np.array([[100.0, 100.0], [265.0, 195.0], [11.0, 100.0]])
    np.testing.assert_array_equal(World(_scenario()).blocked(pos), [False, True, True])
    np.testing.assert_array_equal(World(_scenario(obstacles=False)).blocked(pos),
                                  [False, False, True])


# -- robot contacts -----------------------------------------------------------

def test_robot_contacts():
    world = World(_scenario())
    pos = np.array([[0.0, 0.0], [9.0, 0.0], [30.0, 0.0], [30.0, 9.99], [60.0, 0.0],
                    [70.0, 0.0]])
    assert world.robot_contacts(pos) == {(0, 1), (2, 3)}      # 10 apart just touch
    assert world.robot_contacts(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])) == \
        {(0, 1), (0, 2), (1, 2)}
    assert world.robot_contacts(np.array([[0.0, 0.0]])) == set()


def test_a_lazy_scan_reads_like_the_pair_and_casts_once_when_read():
    calls = []
    angles = np.array([-0.5, 0.0, 0.5])

    def cast():
        calls.append(1)
        return np.array([1.0, 2.0, 3.0])
    scan = LazyScan(cast, angles)
    assert len(scan) == 2 and scan[1] is angles and scan[-1] is angles
    assert not calls and not scan.was_cast          # nothing cast until the ranges are read
    ranges, bearings = scan
    assert bearings is angles and list(ranges) == [1.0, 2.0, 3.0]
    assert scan[0] is ranges and scan[-2] is ranges and scan.was_cast
    assert len(calls) == 1
    with pytest.raises(IndexError, match='pair'):
        scan[2]


@pytest.mark.parametrize('kernels', ['numpy', 'auto'])
@pytest.mark.parametrize('name', ['paper_set1_5pct', 'hardware_three_robots'])
def test_the_bases_scanner_gives_the_rows_of_scan(name, kernels, monkeypatch):
    monkeypatch.setenv('CONSENSUS_KERNELS', kernels)      # each robot's cast, or all at once
    scenario = load_scenario(name)
    bases = Bases(scenario)
    bases.apply([(scenario.motion.v_max, 0.1)] * scenario.n)     # not the start poses
    for rear in (False, True):
        rows = bases.scan(rear=rear)
        one = bases.scanner(rear=rear)
        for k in reversed(range(scenario.n)):
            np.testing.assert_array_equal(one(k), rows[k])
        bases.apply([(scenario.motion.v_max, 0.0)] * scenario.n)
        # The poses were taken when the scanner was made, not when it is read.
        np.testing.assert_array_equal(one(0), rows[0])
