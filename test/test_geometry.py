"""Tests of the plane geometry helpers (angles, polygons, no-comm zones)."""

import math
import os

from consensus_agent.geometry import (
    disc_overlaps_polygon, in_no_comm_zone, link_open, point_in_polygon, points_in_any,
    points_in_polygon, polygon_area, polygon_array, polygon_edges, PolygonSet,
    segment_point_distance, wrap_angle)
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

TWO_PI = 2.0 * math.pi

SQUARE = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
# L-shape: a 4 x 1 foot and a 1 x 4 leg, area 7.
L_SHAPE = ((0.0, 0.0), (4.0, 0.0), (4.0, 1.0), (1.0, 1.0), (1.0, 4.0), (0.0, 4.0))


def _star(points=5, outer=2.0, inner=0.8, cx=0.0, cy=0.0):
    """Return a counter-clockwise star with its first tip pointing north."""
    vertices = []
    for k in range(2 * points):
        radius = outer if k % 2 == 0 else inner
        angle = math.pi / 2.0 + k * math.pi / points
        vertices.append((cx + radius * math.cos(angle), cy + radius * math.sin(angle)))
    return tuple(vertices)


STAR = _star()


def _winding_inside(x, y, polygon):
    """
    Return True when (x, y) lies inside ``polygon`` by the winding number.

    An independent reference: sums signed crossings of the upward ray, one
    point and one edge at a time, in plain Python.
    """
    winding = 0
    n = len(polygon)
    for k in range(n):
        x0, y0 = polygon[k]
        x1, y1 = polygon[(k + 1) % n]
        side = (x1 - x0) * (y - y0) - (x - x0) * (y1 - y0)
        if y0 <= y < y1 and side > 0.0:
            winding += 1
        elif y1 <= y < y0 and side < 0.0:
            winding -= 1
    return winding != 0


def _crossing_inside(x, y, polygon):
    """Return True when (x, y) lies inside ``polygon`` by a scalar ray-crossing count."""
    inside = False
    n = len(polygon)
    for k in range(n):
        x0, y0 = polygon[k]
        x1, y1 = polygon[(k + 1) % n]
        if (y0 > y) != (y1 > y):
            if x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
                inside = not inside
    return inside


# -- wrap_angle ---------------------------------------------------------------

@pytest.mark.parametrize('angle, expected', [
    (0.0, 0.0),
    (1.0, 1.0),
    (-1.0, -1.0),
    (math.pi, -math.pi),
    (-math.pi, -math.pi),
    (TWO_PI, 0.0),
    (-TWO_PI, 0.0),
    (1.5 * math.pi, -0.5 * math.pi),
    (-1.5 * math.pi, 0.5 * math.pi),
    (3.0 * math.pi, -math.pi),
    (-3.0 * math.pi, -math.pi),
    (7.0, 7.0 - TWO_PI),
    (-7.0, -7.0 + TWO_PI),
    (100.0, 100.0 - 16.0 * TWO_PI),
])
def test_wrap_angle_known_values(angle, expected):
    assert wrap_angle(angle) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_pi_edges():
    """Keep the half-open range [-pi, pi) exactly, also one ulp outside it."""
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    below = math.nextafter(-math.pi, -10.0)
    above = math.nextafter(math.pi, 10.0)
    inside = math.nextafter(math.pi, 0.0)
    for angle in (below, above, inside):
        wrapped = wrap_angle(angle)
        assert -math.pi <= wrapped < math.pi
        assert abs(math.remainder(wrapped - angle, TWO_PI)) < 1e-12


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_range_and_equivalence(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    turns = (angle - wrapped) / TWO_PI
    assert abs(turns - round(turns)) < 1e-9


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_angle_idempotent(angle):
    once = wrap_angle(angle)
    twice = wrap_angle(once)
    assert -math.pi <= twice < math.pi
    assert abs(math.remainder(twice - once, TWO_PI)) < 1e-12
    if -math.pi + 1e-9 < once < math.pi - 1e-9:
        assert twice == pytest.approx(once, abs=1e-12)


# -- polygons -----------------------------------------------------------------

def test_polygon_area_sign_and_value():
    assert polygon_area(SQUARE) == pytest.approx(4.0)
    assert polygon_area(SQUARE[::-1]) == pytest.approx(-4.0)
    assert polygon_area(((0.0, 0.0), (3.0, 0.0), (0.0, 4.0))) == pytest.approx(6.0)
    assert polygon_area(L_SHAPE) == pytest.approx(7.0)
    assert polygon_area(L_SHAPE[::-1]) == pytest.approx(-7.0)
    # Star: 10 triangles centre-outer-inner, each 1/2 R r sin(pi/5).
    star_area = 10 * 0.5 * 2.0 * 0.8 * math.sin(math.pi / 5.0)
    assert polygon_area(STAR) == pytest.approx(star_area)


def test_polygon_area_shift_invariant():
    shifted = tuple((x + 1000.0, y - 500.0) for x, y in L_SHAPE)
    assert polygon_area(shifted) == pytest.approx(7.0, rel=1e-9)


@pytest.mark.parametrize('bad', [
    ((0.0, 0.0), (1.0, 1.0)),
    (),
    ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
])
def test_polygon_array_rejects_bad_shapes(bad):
    with pytest.raises(ValueError):
        polygon_array(bad)


def test_polygon_edges_close_the_loop():
    edges = polygon_edges(SQUARE)
    assert edges.shape == (4, 4)
    np.testing.assert_array_equal(edges[-1], [0.0, 2.0, 0.0, 0.0])
    np.testing.assert_array_equal(edges[:, 2:4], np.roll(edges[:, 0:2], -1, axis=0))


@pytest.mark.parametrize('polygon, inside, outside', [
    (SQUARE,
     [(1.0, 1.0), (0.1, 0.1), (1.9, 1.9), (0.5, 1.5)],
     [(-0.1, 1.0), (2.1, 1.0), (1.0, -0.1), (1.0, 2.1), (3.0, 3.0), (-1.0, -1.0)]),
    # The rays of (0.5, 1.0) and (0.5, 4.0 - 1e-9) pass through vertices.
    (L_SHAPE,
     [(0.5, 0.5), (3.5, 0.5), (0.5, 3.5), (0.5, 1.0), (2.0, 0.999), (0.5, 4.0 - 1e-9)],
     [(2.0, 2.0), (3.0, 3.0), (1.001, 1.001), (5.0, 0.5), (-1.0, 2.0), (2.0, 4.0),
      (0.5, 4.5), (0.5, -0.5)]),
    (STAR,
     [(0.0, 0.0), (0.0, 1.8), (0.3, 0.3), (-0.5, -0.2),
      (1.7 * math.cos(math.radians(18.0)), 1.7 * math.sin(math.radians(18.0)))],
     [(1.2 * math.cos(math.radians(126.0)), 1.2 * math.sin(math.radians(126.0))),
      (1.0 * math.cos(math.radians(54.0)), 1.0 * math.sin(math.radians(54.0))),
      (0.0, 2.1), (0.0, -1.5), (3.0, 0.0), (-1.0, 1.5)]),
])
def test_point_in_polygon_hand_picked(polygon, inside, outside):
    for x, y in inside:
        assert point_in_polygon(x, y, polygon), (x, y)
    for x, y in outside:
        assert not point_in_polygon(x, y, polygon), (x, y)
    pts = np.array(inside + outside)
    expected = [True] * len(inside) + [False] * len(outside)
    np.testing.assert_array_equal(points_in_polygon(pts, polygon), expected)
    # Orientation does not matter.
    np.testing.assert_array_equal(points_in_polygon(pts, polygon[::-1]), expected)


def test_points_in_polygon_shapes():
    result = points_in_polygon(np.array([1.0, 1.0]), SQUARE)
    assert result.shape == (1,) and result.dtype == bool and result[0]
    assert points_in_polygon(np.zeros((0, 2)), SQUARE).shape == (0,)
    assert isinstance(point_in_polygon(1.0, 1.0, SQUARE), bool)


def _away_from_edges(points, polygon, margin=1e-7):
    edges = polygon_edges(polygon)
    return np.array([segment_point_distance(edges, x, y).min() > margin for x, y in points])


@pytest.mark.parametrize('polygon', [SQUARE, L_SHAPE, STAR, _star(7, 5.0, 1.0, 3.0, -2.0)])
def test_points_in_polygon_vs_references_seeded(polygon):
    rng = np.random.default_rng(1234)
    v = np.asarray(polygon)
    low, high = v.min(axis=0) - 1.0, v.max(axis=0) + 1.0
    pts = rng.uniform(low, high, size=(2000, 2))
    pts = pts[_away_from_edges(pts, polygon)]
    got = points_in_polygon(pts, polygon)
    crossing = np.array([_crossing_inside(x, y, polygon) for x, y in pts])
    winding = np.array([_winding_inside(x, y, polygon) for x, y in pts])
    np.testing.assert_array_equal(got, crossing)
    np.testing.assert_array_equal(got, winding)
    assert 0 < got.sum() < len(got)


@st.composite
def star_polygons(draw):
    """Draw a simple star-shaped polygon (sorted angles, random radii)."""
    k = draw(st.integers(min_value=3, max_value=12))
    angles = sorted(draw(st.lists(st.floats(min_value=0.0, max_value=TWO_PI - 1e-3),
                                  min_size=k, max_size=k, unique=True)))
    gaps = np.diff(np.r_[angles, angles[0] + TWO_PI])
    if gaps.min() < 1e-2 or gaps.max() > math.pi - 1e-2:
        angles = list(np.linspace(0.0, TWO_PI, k, endpoint=False))
    radii = draw(st.lists(st.floats(min_value=0.2, max_value=5.0), min_size=k, max_size=k))
    cx = draw(st.floats(min_value=-50.0, max_value=50.0))
    cy = draw(st.floats(min_value=-50.0, max_value=50.0))
    return tuple((cx + r * math.cos(a), cy + r * math.sin(a)) for a, r in zip(angles, radii))


@settings(max_examples=60, deadline=None)
@given(star_polygons(), st.integers(min_value=0, max_value=2 ** 32 - 1))
def test_points_in_polygon_vs_winding_random(polygon, seed):
    rng = np.random.default_rng(seed)
    v = np.asarray(polygon)
    pts = rng.uniform(v.min(axis=0) - 1.0, v.max(axis=0) + 1.0, size=(200, 2))
    pts = pts[_away_from_edges(pts, polygon, 1e-6)]
    got = points_in_polygon(pts, polygon)
    expected = np.array([_winding_inside(x, y, polygon) for x, y in pts], dtype=bool)
    np.testing.assert_array_equal(got, expected)


# -- PolygonSet ---------------------------------------------------------------

def test_polygon_set_is_or_of_polygons():
    polygons = [SQUARE, tuple((x + 5.0, y) for x, y in L_SHAPE), _star(cx=2.0, cy=6.0)]
    pset = PolygonSet(polygons)
    assert len(pset) == 3
    rng = np.random.default_rng(7)
    pts = rng.uniform((-1.0, -1.0), (10.0, 9.0), size=(3000, 2))
    expected = np.zeros(len(pts), dtype=bool)
    for polygon in polygons:
        expected |= points_in_polygon(pts, polygon)
    got = pset.contains(pts)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(points_in_any(pts, polygons), expected)
    np.testing.assert_array_equal(points_in_any(pts, pset), expected)
    assert expected.any() and not expected.all()


@pytest.mark.parametrize('seed', range(4))
def test_the_compiled_zone_test_gives_numpys_answers(seed, monkeypatch):
    from consensus_agent import compiled
    if not compiled.compiled_available():
        if os.environ.get('CONSENSUS_REQUIRE_NUMBA') == '1':
            raise RuntimeError('CONSENSUS_REQUIRE_NUMBA=1 but numba does not import')
        pytest.skip('numba is not installed (the "fast" extra)')
    rng = np.random.default_rng(seed)
    polygons = [SQUARE, tuple((x + 5.0, y) for x, y in L_SHAPE), _star(cx=2.0, cy=6.0),
                tuple((x + 1.0, y) for x, y in SQUARE),           # overlapping the first
                ((7.0, 7.0), (9.0, 7.0), (9.0, 7.0 + 1e-12), (7.0, 8.5))]   # a sliver
    polygons = polygons[:int(rng.integers(1, len(polygons) + 1))]
    vertices = np.vstack([polygon_array(p) for p in polygons])
    middles = np.vstack([(polygon_array(p) + np.roll(polygon_array(p), 1, axis=0)) / 2.0
                         for p in polygons])
    pts = np.vstack([rng.uniform((-1.0, -1.0), (10.0, 9.0), size=(5000, 2)), vertices,
                     middles, vertices + rng.normal(0.0, 1e-9, vertices.shape)])
    plain = PolygonSet(polygons, compiled=False).contains(pts)
    fast = PolygonSet(polygons, compiled=True).contains(pts)
    np.testing.assert_array_equal(fast, plain)
    assert plain.any() and not plain.all()
    monkeypatch.setenv(compiled.ENV, 'numpy')               # the default follows the choice
    assert PolygonSet(polygons)._kernel_edges is None


def test_polygon_set_overlapping_polygons_still_inside():
    """A point inside two overlapping polygons is inside their union (OR, not XOR)."""
    pset = PolygonSet([SQUARE, tuple((x + 1.0, y) for x, y in SQUARE)])
    np.testing.assert_array_equal(pset.contains([(1.5, 1.0), (0.5, 1.0), (2.5, 1.0),
                                                 (3.5, 1.0)]), [True, True, True, False])


def test_polygon_set_empty():
    pset = PolygonSet([])
    assert len(pset) == 0
    got = pset.contains(np.array([[0.0, 0.0], [1.0, 1.0], [5.0, -3.0]]))
    assert got.shape == (3,) and got.dtype == bool and not got.any()
    assert not in_no_comm_zone(0.0, 0.0, [])


def test_polygon_set_single_point():
    pset = PolygonSet([SQUARE])
    np.testing.assert_array_equal(pset.contains((1.0, 1.0)), [True])
    np.testing.assert_array_equal(pset.contains((3.0, 1.0)), [False])


def test_in_no_comm_zone():
    zones = [SQUARE, L_SHAPE]
    assert in_no_comm_zone(1.0, 1.0, zones)
    assert in_no_comm_zone(3.5, 0.5, zones)
    assert not in_no_comm_zone(3.0, 3.0, zones)
    assert in_no_comm_zone(3.5, 0.5, PolygonSet(zones))


# -- link_open ----------------------------------------------------------------

ZONE = ((10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0))


def test_link_open_sender_inside():
    assert not link_open((15.0, 15.0), (0.0, 0.0), [ZONE])


def test_link_open_receiver_inside():
    assert not link_open((0.0, 0.0), (15.0, 15.0), [ZONE])


def test_link_open_both_inside():
    assert not link_open((12.0, 12.0), (18.0, 18.0), [ZONE])


def test_link_open_both_outside():
    # The straight line between them crosses the zone: position-based, not line of sight.
    assert link_open((0.0, 15.0), (30.0, 15.0), [ZONE])
    assert link_open((0.0, 0.0), (5.0, 5.0), [ZONE])


def test_link_open_no_zones():
    assert link_open((15.0, 15.0), (0.0, 0.0), [])
    assert link_open((15.0, 15.0), (0.0, 0.0), ())


def test_link_open_accepts_generator_and_several_zones():
    far = tuple((x + 100.0, y) for x, y in ZONE)
    assert not link_open((0.0, 0.0), (115.0, 15.0), (z for z in (ZONE, far)))
    assert link_open((0.0, 0.0), (50.0, 15.0), (z for z in (ZONE, far)))


# -- distances and discs ------------------------------------------------------

def test_segment_point_distance_analytic():
    edges = np.array([[0.0, 0.0, 4.0, 0.0],      # horizontal
                      [0.0, 0.0, 0.0, 4.0],      # vertical
                      [0.0, 0.0, 3.0, 3.0],      # diagonal
                      [1.0, 1.0, 1.0, 1.0]])     # degenerate (a point)
    d = segment_point_distance(edges, 2.0, 3.0)
    assert d.shape == (4,)
    np.testing.assert_allclose(d, [3.0, 2.0, 1.0 / math.sqrt(2.0), math.sqrt(5.0)])
    # Beyond the ends the distance is to the nearest endpoint.
    d = segment_point_distance(edges[:1], -3.0, 4.0)
    np.testing.assert_allclose(d, [5.0])
    d = segment_point_distance(edges[:1], 7.0, -4.0)
    np.testing.assert_allclose(d, [5.0])
    # On the segment.
    np.testing.assert_allclose(segment_point_distance(edges[:1], 2.5, 0.0), [0.0])


def test_segment_point_distance_reversed_segment():
    a = segment_point_distance(np.array([[0.0, 0.0, 4.0, 2.0]]), 1.0, 3.0)
    b = segment_point_distance(np.array([[4.0, 2.0, 0.0, 0.0]]), 1.0, 3.0)
    np.testing.assert_allclose(a, b)
    # Distance to the line 2y = x: |x - 2y| / sqrt(5); foot inside the segment.
    np.testing.assert_allclose(a, [abs(1.0 - 6.0) / math.sqrt(5.0)])


BOX = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))


def test_disc_overlaps_polygon_centre_inside():
    assert disc_overlaps_polygon(5.0, 5.0, 0.1, BOX)
    assert disc_overlaps_polygon(5.0, 5.0, 0.0, BOX)


def test_disc_overlaps_polygon_near_edge():
    assert disc_overlaps_polygon(12.0, 5.0, 3.0, BOX)        # 2 from the edge
    assert not disc_overlaps_polygon(12.0, 5.0, 1.9, BOX)
    assert not disc_overlaps_polygon(12.0, 5.0, 2.0, BOX)    # touching is no overlap
    assert disc_overlaps_polygon(5.0, -1.0, 1.5, BOX)
    # Near a corner the distance is to the vertex: (13, 14) is 5 from (10, 10).
    assert disc_overlaps_polygon(13.0, 14.0, 5.01, BOX)
    assert not disc_overlaps_polygon(13.0, 14.0, 4.99, BOX)


def test_disc_overlaps_polygon_far():
    assert not disc_overlaps_polygon(30.0, 30.0, 5.0, BOX)
    assert not disc_overlaps_polygon(-20.0, 5.0, 19.0, BOX)


def test_disc_overlaps_concave_notch():
    # In the notch of the L, 0.5 from both inner edges.
    assert not disc_overlaps_polygon(1.5, 1.5, 0.4, L_SHAPE)
    assert disc_overlaps_polygon(1.5, 1.5, 0.6, L_SHAPE)
