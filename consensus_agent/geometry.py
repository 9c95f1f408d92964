"""
Plane geometry: angles, polygons and the no-comm zone test.

Everything here takes plain floats or numpy arrays, so that the batch
simulator and the ROS nodes share the same code.
"""

import math
from typing import Iterable, Sequence, Tuple

import numpy as np

Point = Tuple[float, float]
Polygon = Sequence[Point]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    # Float % may round up to the divisor itself (e.g. for -pi - 1 ulp): that is -pi.
    return wrapped if wrapped < math.pi else -math.pi


def polygon_array(polygon: Polygon) -> np.ndarray:
    """Return a polygon's vertices as a float (m, 2) array."""
    vertices = np.asarray(polygon, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3:
        raise ValueError(f'a polygon needs at least 3 (x, y) vertices, got shape '
                         f'{vertices.shape}')
    return vertices


def polygon_area(polygon: Polygon) -> float:
    """Return the signed area (positive when counter-clockwise)."""
    v = polygon_array(polygon)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def points_in_polygon(points: np.ndarray, polygon: Polygon) -> np.ndarray:
    """
    Return a bool array: which of the (k, 2) ``points`` lie inside ``polygon``.

    Even-odd crossing rule, vectorised over points and edges.  Points exactly
    on an edge may fall either way, as with any crossing test.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    v = polygon_array(polygon)
    x0, y0 = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    px = pts[:, 0:1]
    py = pts[:, 1:2]
    straddles = (y0 > py) != (y1 > py)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    crossings = straddles & (px < x_cross)
    return (np.count_nonzero(crossings, axis=1) % 2) == 1


def point_in_polygon(x: float, y: float, polygon: Polygon) -> bool:
    """Return True when (x, y) lies inside ``polygon``."""
    return bool(points_in_polygon(np.array([[x, y]]), polygon)[0])


class PolygonSet:
    """Polygons prepared once for fast, vectorised inside tests."""

    def __init__(self, polygons: Iterable[Polygon]):
        """Stack the edges of ``polygons``; an empty set contains nothing."""
        self.polygons = tuple(tuple(map(tuple, polygon_array(p))) for p in polygons)
        edges = [polygon_edges(p) for p in self.polygons]
        self._starts = np.cumsum([0] + [len(e) for e in edges[:-1]])
        stacked = np.vstack(edges) if edges else np.zeros((0, 4))
        self._x0, self._y0, self._x1, self._y1 = (stacked[:, c][None, :] for c in range(4))
        with np.errstate(divide='ignore', invalid='ignore'):
            self._slope = (self._x1 - self._x0) / (self._y1 - self._y0)

    def __len__(self) -> int:
        """Return the number of polygons."""
        return len(self.polygons)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Return which of the (k, 2) ``points`` lie inside at least one polygon."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.polygons:
            return np.zeros(len(pts), dtype=bool)
        px, py = pts[:, 0:1], pts[:, 1:2]
        straddles = (self._y0 > py) != (self._y1 > py)
        with np.errstate(invalid='ignore'):
            crossings = straddles & (px < self._x0 + (py - self._y0) * self._slope)
        counts = np.add.reduceat(crossings.astype(np.int32), self._starts, axis=1)
        return np.any(counts % 2 == 1, axis=1)


def points_in_any(points: np.ndarray, polygons: Iterable[Polygon]) -> np.ndarray:
    """Return which of the (k, 2) ``points`` lie inside at least one polygon."""
    if not isinstance(polygons, PolygonSet):
        polygons = PolygonSet(polygons)
    return polygons.contains(points)


def in_no_comm_zone(x: float, y: float, zones: Iterable[Polygon]) -> bool:
    """Return True when the position (x, y) lies inside any no-comm zone."""
    return bool(points_in_any(np.array([[x, y]]), zones)[0])


def link_open(sender: Point, receiver: Point, zones: Iterable[Polygon]) -> bool:
    """
    Return True when a message from ``sender`` can reach ``receiver``.

    Position-based switching (paper section 2): a broadcast counts only when
    neither the sender's nor the receiver's position is inside a no-comm zone.
    Whether the two are neighbours at all is the adjacency's business.
    """
    zones = tuple(zones)
    if not zones:
        return True
    inside = points_in_any(np.array([sender, receiver], dtype=float), zones)
    return not bool(inside.any())


def polygon_edges(polygon: Polygon) -> np.ndarray:
    """Return the polygon's edges as an (m, 4) array of x0, y0, x1, y1."""
    v = polygon_array(polygon)
    return np.hstack([v, np.roll(v, -1, axis=0)])


def segment_point_distance(edges: np.ndarray, x: float, y: float) -> np.ndarray:
    """Return the distance from (x, y) to each segment of an (m, 4) array."""
    x0, y0, x1, y1 = edges.T
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(length2 > 0.0, ((x - x0) * dx + (y - y0) * dy) / length2, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.hypot(x0 + s * dx - x, y0 + s * dy - y)


def disc_overlaps_polygon(x: float, y: float, radius: float, polygon: Polygon) -> bool:
    """Return True when the disc of ``radius`` at (x, y) overlaps ``polygon``."""
    if point_in_polygon(x, y, polygon):
        return True
    return bool(segment_point_distance(polygon_edges(polygon), x, y).min() < radius)
