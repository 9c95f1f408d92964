"""
The no-comm zone test, compiled (numba), with numpy's answers.

:meth:`consensus_agent.geometry.PolygonSet.contains` asks, once per step of
a simulation, which robots are inside a zone: a crossing-number test of a
dozen points against a few dozen edges, which in numpy is a dozen small array
operations whose overhead is all of its time.  :func:`contains` runs the same
test point by point with the same expression for each crossing
(``px < x0 + (py - y0) * slope`` on the edges the point's row straddles), so
it gives the same booleans; ``test/test_geometry.py`` holds the two equal.
numba is imported on first use only.
"""

import functools

from consensus_agent.compiled import jit
import numpy as np


def _contains(px, py, x0, y0, y1, slope, starts, out):  # pragma: no cover
    # PolygonSet.contains point by point: a point is inside a polygon when the
    # ray to +x crosses an odd number of its edges, and inside the set when it
    # is inside any polygon.  Only straddling edges are tested, where numpy
    # masks the others out (their slope may be inf or nan).
    edges = x0.shape[0]
    polygons = starts.shape[0]
    # Each polygon's lowest and highest vertex: a point below the one or at
    # or above the other straddles none of its edges (no crossing to count).
    low = np.full(polygons, np.inf)
    high = np.full(polygons, -np.inf)
    for p in range(polygons):
        end = starts[p + 1] if p + 1 < polygons else edges
        for e in range(starts[p], end):
            low[p] = min(low[p], y0[e], y1[e])
            high[p] = max(high[p], y0[e], y1[e])
    for i in range(px.shape[0]):
        x, y = px[i], py[i]
        inside = False
        for p in range(polygons):
            if not (y >= low[p] and y < high[p]):
                continue
            end = starts[p + 1] if p + 1 < polygons else edges
            crossings = 0
            for e in range(starts[p], end):
                if (y0[e] > y) != (y1[e] > y) and x < x0[e] + (y - y0[e]) * slope[e]:
                    crossings += 1
            if crossings % 2 == 1:
                inside = True
                break
        out[i] = inside
    return out


def contains(points: np.ndarray, edges: tuple) -> np.ndarray:
    """
    Return which of the (k, 2) ``points`` lie inside at least one polygon.

    ``edges`` = (x0, y0, y1, slope, starts): the edges' first ends, their
    second ends' y and their slopes dx / dy as (m,) contiguous arrays, and
    where each polygon's edges start (int64).
    """
    f = np.ascontiguousarray
    return jit(_contains)(f(points[:, 0]), f(points[:, 1]), *edges,
                          np.empty(len(points), dtype=np.bool_))


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """Compile the zone test now (or load it from numba's cache), once per process."""
    x0, y0 = np.array([0.0, 1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0, 1.0])
    y1 = np.roll(y0, -1)
    with np.errstate(divide='ignore', invalid='ignore'):
        slope = (np.roll(x0, -1) - x0) / (y1 - y0)
    contains(np.array([[0.5, 0.5]]), (x0, y0, y1, slope, np.array([0], dtype=np.int64)))


__all__ = ['contains', 'warm_up']
