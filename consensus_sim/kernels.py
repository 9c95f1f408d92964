"""
Compiled kernels for the simulator's hot loops, where numba is installed.

The laser of a fleet of up to :data:`consensus_sim.culling.BRUTE_FORCE_ROBOTS`
robots costs a few dozen small numpy operations per step, each on arrays of a
few thousand entries; their overhead, not their arithmetic, is most of a
study's laser time.  :func:`cast_scan` casts every robot's beams against the
walls, the obstacles and the other robots' discs in one compiled loop, with
the arithmetic of :func:`consensus_sim.world.cast_axis_aligned`,
:func:`consensus_sim.world.cast_segments` and
:func:`consensus_sim.world.cast_discs` written out expression by expression
(same operands, same order, IEEE division and square root, no fused or
reordered arithmetic), so every range is equal to the bit to the numpy one:
``test/test_kernels.py`` holds the two equal on the shipped scenarios and on
generated arenas, and whole runs equal mode for mode and position for
position.

numba is optional (the ``fast`` extra); :mod:`consensus_agent.compiled`
decides whether the kernels run (``CONSENSUS_KERNELS``).  They compile on
first use (about a second per process) and are cached beside this module, or
in numba's user cache where that is not writable.
"""

import functools
import math

from consensus_agent.compiled import CHOICES, compiled_available, describe, ENV, use_compiled
import numpy as np


def _cast_scan(ox, oy, cos_b, sin_b, vertical, horizontal, oblique,
               px, py, own, radius, range_max):                       # pragma: no cover
    # (numba compiles this; coverage sees only the numpy path of the tests)
    m, beams = cos_b.shape
    out = np.empty((m, beams))
    n = px.shape[0]
    r2 = radius * radius
    for i in range(m):
        oxi = ox[i]
        oyi = oy[i]
        for k in range(beams):
            dx = cos_b[i, k]
            dy = sin_b[i, k]
            best = math.inf
            # cast_axis_aligned: vertical rows (x, y_low, y_high) ...
            for s in range(vertical.shape[0]):
                t = (vertical[s, 0] - oxi) / dx
                at = oyi + t * dy
                if t >= 0.0 and at >= vertical[s, 1] and at <= vertical[s, 2] and t < best:
                    best = t
            # ... and horizontal rows (y, x_low, x_high).
            for s in range(horizontal.shape[0]):
                t = (horizontal[s, 0] - oyi) / dy
                at = oxi + t * dx
                if t >= 0.0 and at >= horizontal[s, 1] and at <= horizontal[s, 2] \
                        and t < best:
                    best = t
            # cast_segments: any other edge.
            for s in range(oblique.shape[0]):
                ax = oblique[s, 0]
                ay = oblique[s, 1]
                sx = oblique[s, 2] - ax
                sy = oblique[s, 3] - ay
                qx = ax - oxi
                qy = ay - oyi
                denom = dx * sy - dy * sx
                t = (qx * sy - qy * sx) / denom
                u = (qx * dy - qy * dx) / denom
                if t >= 0.0 and u >= 0.0 and u <= 1.0 and t < best:
                    best = t
            # cast_discs: the other robots.
            for j in range(n):
                if j == own[i]:
                    continue
                fx = oxi - px[j]
                fy = oyi - py[j]
                fd = dx * fx + dy * fy
                c = fx * fx + fy * fy - r2
                disc = fd * fd - c
                if disc >= 0.0:
                    t = -fd - math.sqrt(disc)
                    if t >= 0.0 and t < best:
                        best = t
            out[i, k] = math.inf if best > range_max else best
    return out


@functools.lru_cache(maxsize=1)
def _compiled_cast_scan():
    """Return :func:`_cast_scan` compiled (numba compiles it on its first call)."""
    import numba                        # the 'fast' extra, only where it is used
    return numba.njit(cache=True, error_model='numpy', nogil=True)(_cast_scan)


def cast_scan(origins: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray,
              vertical: np.ndarray, horizontal: np.ndarray, oblique: np.ndarray,
              centres: np.ndarray, own: np.ndarray, radius: float,
              range_max: float) -> np.ndarray:
    """
    Return the ranges (m, beams) of the scans from ``origins`` (m, 2), compiled.

    ``cos_b`` and ``sin_b`` (m, beams) are the beams' direction cosines;
    ``vertical``, ``horizontal`` and ``oblique`` the edges as
    :func:`consensus_sim.world.split_axis_aligned` gives them; ``centres``
    (n, 2) every robot's disc, ``own[i]`` the index of scan i's own robot
    (not seen; -1: none).  Ranges above ``range_max`` are ``inf``.
    """
    f = np.ascontiguousarray
    return _compiled_cast_scan()(
        f(origins[:, 0], dtype=float), f(origins[:, 1], dtype=float),
        f(cos_b, dtype=float), f(sin_b, dtype=float),
        f(vertical, dtype=float).reshape(-1, 3), f(horizontal, dtype=float).reshape(-1, 3),
        f(oblique, dtype=float).reshape(-1, 4),
        f(centres[:, 0], dtype=float), f(centres[:, 1], dtype=float),
        f(own, dtype=np.int64), float(radius), float(range_max))


def warm_up() -> None:
    """Compile :func:`cast_scan` now (or load it from numba's cache), not in a step."""
    cast_scan(np.zeros((1, 2)), np.ones((1, 2)), np.zeros((1, 2)), np.zeros((1, 3)),
              np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((2, 2)),
              np.zeros(1, dtype=np.int64), 1.0, 10.0)


__all__ = ['cast_scan', 'CHOICES', 'compiled_available', 'describe', 'ENV', 'use_compiled',
           'warm_up']
