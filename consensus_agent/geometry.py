"""
Plane geometry: angles, polygons and the no-comm zone test.

Everything here takes plain floats or numpy arrays, so that the batch
simulator and the ROS nodes share the same code.
"""

import math
from typing import Iterable, Optional, Sequence, Tuple

from consensus_agent import geometry_kernels
from consensus_agent.compiled import use_compiled
import numpy as np

Point = Tuple[float, float]
Polygon = Sequence[Point]

#: Tolerance of the exact segment tests (scenario lengths).
EPSILON = 1e-9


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

    def __init__(self, polygons: Iterable[Polygon], compiled: Optional[bool] = None):
        """
        Stack the edges of ``polygons``; an empty set contains nothing.

        ``compiled``: test with the compiled kernel
        (:func:`consensus_agent.geometry_kernels.contains`, the same answers);
        default :func:`consensus_agent.compiled.use_compiled`.
        """
        self.polygons = tuple(tuple(map(tuple, polygon_array(p))) for p in polygons)
        edges = [polygon_edges(p) for p in self.polygons]
        self._starts = np.cumsum([0] + [len(e) for e in edges[:-1]])
        stacked = np.vstack(edges) if edges else np.zeros((0, 4))
        self._x0, self._y0, self._x1, self._y1 = (stacked[:, c][None, :] for c in range(4))
        with np.errstate(divide='ignore', invalid='ignore'):
            self._slope = (self._x1 - self._x0) / (self._y1 - self._y0)
        self._kernel_edges = None
        if self.polygons and (use_compiled() if compiled is None else compiled):
            geometry_kernels.warm_up()
            self._kernel_edges = tuple(np.ascontiguousarray(a[0]) for a in (
                self._x0, self._y0, self._y1, self._slope)) + (
                np.asarray(self._starts, dtype=np.int64),)

    def __len__(self) -> int:
        """Return the number of polygons."""
        return len(self.polygons)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Return which of the (k, 2) ``points`` lie inside at least one polygon."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.polygons:
            return np.zeros(len(pts), dtype=bool)
        if self._kernel_edges is not None:
            return geometry_kernels.contains(pts, self._kernel_edges)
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
    if not isinstance(zones, PolygonSet):
        zones = PolygonSet(zones)
    if not len(zones):
        return True
    inside = zones.contains(np.array([sender, receiver], dtype=float))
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


def cross(o: Point, a: Point, b: Point) -> float:
    """Return the z component of (a - o) x (b - o)."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def on_segment(p: Point, a: Point, b: Point) -> bool:
    """Tell whether ``p``, collinear with segment ab, lies within its bounding box."""
    return (min(a[0], b[0]) - EPSILON <= p[0] <= max(a[0], b[0]) + EPSILON
            and min(a[1], b[1]) - EPSILON <= p[1] <= max(a[1], b[1]) + EPSILON)


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Tell whether the closed segments ab and cd share a point (touching counts)."""
    d1 = cross(c, d, a)
    d2 = cross(c, d, b)
    d3 = cross(a, b, c)
    d4 = cross(a, b, d)
    if ((d1 > 0 > d2 or d1 < 0 < d2) and (d3 > 0 > d4 or d3 < 0 < d4)):
        return True
    return ((abs(d1) <= EPSILON and on_segment(a, c, d))
            or (abs(d2) <= EPSILON and on_segment(b, c, d))
            or (abs(d3) <= EPSILON and on_segment(c, a, b))
            or (abs(d4) <= EPSILON and on_segment(d, a, b)))


def self_intersection(poly: Sequence[Point]) -> Optional[Tuple[int, int]]:
    """
    Return the indices of two edges that cross or overlap, or None for a simple polygon.

    Edge k runs from vertex k to vertex k + 1.  Neighbouring edges may share
    their common vertex only (a fold back along the same line is an overlap).
    """
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        for j in range(i + 1, n):
            c, d = poly[j], poly[(j + 1) % n]
            if j == i + 1 or (i == 0 and j == n - 1):
                # neighbours: share one vertex; overlap only if folded back
                shared, p, q = (b, a, d) if j == i + 1 else (a, b, c)
                if (abs(cross(shared, p, q)) <= EPSILON
                        and (p[0] - shared[0]) * (q[0] - shared[0])
                        + (p[1] - shared[1]) * (q[1] - shared[1]) > 0):
                    return i, j
                continue
            if segments_intersect(a, b, c, d):
                return i, j
    return None


def box_polygon(x0: float, x1: float, y0: float, y1: float) -> Polygon:
    """Return the box [x0, x1] x [y0, y1] as a counter-clockwise polygon."""
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def union_area(polygons: Iterable[Sequence[Point]], x_min: float, x_max: float,
               y_min: float, y_max: float) -> float:
    """
    Return the exact area of the union of simple polygons, clipped to a rectangle.

    Vertical-slab decomposition: the x axis is cut at every vertex, at every
    crossing of two edges and wherever an edge crosses the rectangle's top or
    bottom.  Inside one slab no two edges cross and none crosses a clip line, so
    the length of the union of the polygons' vertical cross-sections is a linear
    function of x there; its value at the slab's mid-line times the slab width is
    the slab's exact area.  Overlapping polygons are counted once.
    """
    polys = [tuple(p) for p in polygons if len(p) >= 3]
    edges = []
    for poly in polys:
        n = len(poly)
        for k in range(n):
            edges.append((poly[k], poly[(k + 1) % n]))
    xs = {x_min, x_max}
    for a, b in edges:
        xs.add(a[0])
        for y_clip in (y_min, y_max):
            if (a[1] - y_clip) * (b[1] - y_clip) < 0.0:
                xs.add(a[0] + (y_clip - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
    for i in range(len(edges)):
        a, b = edges[i]
        for j in range(i + 1, len(edges)):
            c, d = edges[j]
            rx, ry = b[0] - a[0], b[1] - a[1]
            sx, sy = d[0] - c[0], d[1] - c[1]
            denom = rx * sy - ry * sx
            if denom == 0.0:
                continue    # parallel: overlaps start and end at vertices
            t = ((c[0] - a[0]) * sy - (c[1] - a[1]) * sx) / denom
            u = ((c[0] - a[0]) * ry - (c[1] - a[1]) * rx) / denom
            if 0.0 < t < 1.0 and 0.0 < u < 1.0:
                xs.add(a[0] + t * rx)
    cuts = sorted(x for x in xs if x_min <= x <= x_max)
    area = 0.0
    for xa, xb in zip(cuts, cuts[1:]):
        width = xb - xa
        if width <= 0.0:
            continue
        xm = 0.5 * (xa + xb)
        intervals = []
        for poly in polys:
            ys = []
            n = len(poly)
            for k in range(n):
                (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % n]
                if (x0 < xm) != (x1 < xm):
                    ys.append(y0 + (xm - x0) * (y1 - y0) / (x1 - x0))
            ys.sort()
            for lo, hi in zip(ys[0::2], ys[1::2]):
                lo, hi = max(lo, y_min), min(hi, y_max)
                if hi > lo:
                    intervals.append((lo, hi))
        intervals.sort()
        length = 0.0
        top = -math.inf
        for lo, hi in intervals:
            if lo > top:
                length += hi - lo
                top = hi
            elif hi > top:
                length += hi - top
                top = hi
        area += length * width
    return area
