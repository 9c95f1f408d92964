"""
The avoidance rules' per-beam tests, compiled (numba), equal to the bit to numpy.

:func:`consensus_agent.avoidance.avoid` runs on a scan of a few hundred beams
once per robot and step; in numpy that is some forty small array operations,
whose overhead is most of its time.  These loops do the same per beam, with
the arithmetic of the numpy expressions they stand in for written out
operand by operand (no fused or reordered arithmetic; ``sin``, ``cos``,
``asin`` and ``sqrt`` from the C library, as numpy's are here), and the same
tie rules (the first of equal minima, as ``np.argmin``):

* :func:`halt_scan`: :func:`~consensus_agent.avoidance.valid_ranges` and rule
  1 (:func:`~consensus_agent.avoidance.in_halt_reach`): the valid ranges, the
  nearest reading in reach and the extreme angles of those in reach;
* :func:`rules`: rules 2-4 (``avoidance._rules`` and
  :func:`~consensus_agent.avoidance.free_sector_offset`) in the frame of a
  turn.

The decision stays in :mod:`consensus_agent.avoidance`, which calls these
where :func:`consensus_agent.compiled.use_compiled` says so;
``test/test_avoidance_kernels.py`` holds both paths equal on random scans and
whole runs equal.  numba is imported on first use only.
"""

import functools
import math

from consensus_agent.compiled import jit
import numpy as np

_PI = np.pi
_TWO_PI = 2.0 * np.pi


def _halt_scan(ranges, angles, range_min, range_max, halt_distance, stopping, clearance,
               speed_fraction, side_max_angle):                      # pragma: no cover
    # (numba compiles this; coverage sees only the numpy path)
    b = ranges.shape[0]
    r = np.empty(b)
    low = max(range_min, 0.0)
    stop = max(stopping, 0.0)
    edge = side_max_angle + 1e-9
    extra = clearance * speed_fraction
    nearest = -1
    best = math.inf
    a_max = -math.inf
    a_min = math.inf
    view_low = math.inf
    view_high = -math.inf
    # No reach exceeds this (cos <= 1, rounding is monotonic): a reading beyond
    # it is out of reach without its cosine.
    bound = halt_distance + stop
    if clearance != 0.0:
        bound = bound + extra
    for k in range(b):
        x = ranges[k]
        if math.isfinite(x) and x >= low and x <= range_max:
            r[k] = x
        else:
            r[k] = math.inf
        a = angles[k]
        view_low = min(view_low, a)
        view_high = max(view_high, a)
        if r[k] > bound or not abs(a) <= edge:
            continue
        reach = halt_distance + stop * max(math.cos(a), 0.0)
        if clearance != 0.0:
            reach = reach + extra
        if r[k] <= reach:
            if nearest < 0 or r[k] < best:
                best = r[k]
                nearest = k
            a_max = max(a_max, a)
            a_min = min(a_min, a)
    return r, nearest, a_max, a_min, view_low, view_high


def _rules(r, angles, shift, wrap, view_low, view_high, prefer, front_half_angle,
           front_distance, sector_width, corridor_half_width, corridor_min_angle,
           corridor_max_angle, side_distance, side_min_angle, side_max_angle, min_turn,
           max_turn):                                                # pragma: no cover
    b = r.shape[0]
    rel = np.empty(b)
    for k in range(b):                  # avoidance._wrap(angles - shift)
        if wrap:
            turned = angles[k] - shift + _PI
            # x % 2 pi is x itself for x in [0, 2 pi) (numpy's remainder too).
            rel[k] = (turned if 0.0 <= turned < _TWO_PI else turned % _TWO_PI) - _PI
        else:
            rel[k] = angles[k]
    # Rule 2, and free_sector_offset: the sectors in order, the first free one,
    # else the first of those whose nearest reading is farthest.
    front_edge = front_half_angle + 1e-9
    blocked = False
    for k in range(b):
        if abs(rel[k]) <= front_edge and r[k] <= front_distance:
            blocked = True
            break
    if blocked:
        count = int(math.floor(math.pi / 2.0 / sector_width))
        side = 1.0 if prefer >= 0.0 else -1.0
        half = sector_width / 2.0
        tol = sector_width / 2.0 + 1e-9
        far = -1.0
        far_centre = 0.0
        for m in range(1, count + 1):
            for sign in (side, -side):
                c = sign * float(m) * sector_width
                if not (c - half >= view_low and c + half <= view_high):
                    continue
                nearest = math.inf
                for k in range(b):
                    if abs(rel[k] - c) <= tol and r[k] < nearest:
                        nearest = r[k]
                if nearest > front_distance:
                    return 2, c
                if nearest > far:
                    far = nearest
                    far_centre = c
        return 2, far_centre
    # Rule 3: the nearest reading inside the corridor.
    c_low = corridor_min_angle - 1e-9
    c_high = corridor_max_angle + 1e-9
    hit = -1
    best = math.inf
    # The sine only where it can decide: r * sin(a) < w holds for r < w (the
    # product of r and a sine rounds to r at most) and fails for r = inf
    # (inf or nan), as numpy's product does.
    for k in range(b):
        absrel = abs(rel[k])
        if absrel >= c_low and absrel <= c_high and r[k] < math.inf and \
                (r[k] < corridor_half_width or
                 r[k] * math.sin(absrel) < corridor_half_width):
            if hit < 0 or r[k] < best:
                best = r[k]
                hit = k
    if hit >= 0:
        clear_angle = math.asin(min(1.0, corridor_half_width / r[hit]))
        needed = clear_angle - abs(rel[hit]) + min_turn
        needed = max(min_turn, min(max_turn, needed))
        return 3, (-needed if rel[hit] > 0.0 else needed)
    # Rule 4: the nearest reading at the side.
    s_low = side_min_angle - 1e-9
    s_high = side_max_angle + 1e-9
    for k in range(b):
        absrel = abs(rel[k])
        if absrel >= s_low and absrel <= s_high and r[k] <= side_distance:
            if hit < 0 or r[k] < best:
                best = r[k]
                hit = k
    if hit >= 0:
        return 4, (-max_turn if rel[hit] > 0.0 else max_turn)
    return 0, 0.0


#: The compiled _halt_scan and _rules that _avoid_rows calls (set by _rows_kernel).
_HALT_SCAN = _RULES = None


def _avoid_rows(ranges, angles, goal_turn, stopping, speed_fraction, bound, range_min,
                range_max, halt_distance, clearance, side_max_angle, front_half_angle,
                front_distance, sector_width, corridor_half_width, corridor_min_angle,
                corridor_max_angle, side_distance, side_min_angle, min_turn, max_turn, turn,
                halt, rule):                                         # pragma: no cover
    # consensus_sim.vectorised.avoid_many row by row: rule 1, else rules 2-4 in
    # the frame of the goal's turn and, where one fires and the turn is not
    # zero, again in the frame of the present heading; rules 2-4 ignore the
    # readings beyond the row's bound (avoidance.goal_bound; inf: none).
    for i in range(ranges.shape[0]):
        r, nearest, a_max, a_min, low, high = _HALT_SCAN(
            ranges[i], angles, range_min, range_max, halt_distance, stopping[i], clearance,
            speed_fraction[i], side_max_angle)
        if nearest >= 0:
            turn[i] = -max_turn if angles[nearest] > 0.0 else max_turn
            halt[i] = True
            rule[i] = 1
            continue
        halt[i] = False
        if bound[i] < np.inf:
            for k in range(r.shape[0]):
                if r[k] > bound[i]:
                    r[k] = np.inf
        g = goal_turn[i]
        found, offset = _RULES(r, angles, g, True, low - g, high - g, g, front_half_angle,
                               front_distance, sector_width, corridor_half_width,
                               corridor_min_angle, corridor_max_angle, side_distance,
                               side_min_angle, side_max_angle, min_turn, max_turn)
        chosen = g if found == 0 else offset
        rule[i] = found
        if found != 0 and g != 0.0:
            now, now_turn = _RULES(r, angles, 0.0, False, low, high, g, front_half_angle,
                                   front_distance, sector_width, corridor_half_width,
                                   corridor_min_angle, corridor_max_angle, side_distance,
                                   side_min_angle, side_max_angle, min_turn, max_turn)
            if now == 0:
                chosen = 0.0
            else:
                chosen = now_turn
                rule[i] = now
        # avoidance._limited: max(-max_turn, min(max_turn, turn)), Python's ties.
        chosen = chosen if chosen < max_turn else max_turn
        turn[i] = chosen if chosen > -max_turn else -max_turn


@functools.lru_cache(maxsize=1)
def _rows_kernel():
    """Return the compiled :func:`_avoid_rows`, with the kernels it calls in place."""
    globals()['_HALT_SCAN'] = jit(_halt_scan)
    globals()['_RULES'] = jit(_rules)
    return jit(_avoid_rows)


def avoid_rows(ranges: np.ndarray, angles: np.ndarray, goal_turn: np.ndarray, params,
               range_min: float, range_max: float, stopping: np.ndarray,
               speed_fraction: np.ndarray, bound: np.ndarray):
    """
    Return (turn, halt, rule) arrays of :func:`consensus_sim.vectorised.avoid_many`.

    One compiled loop over the rows of ``ranges`` (m, b), each row decided as
    :func:`consensus_agent.avoidance.avoid` decides it without the options
    that have no vectorised mirror, with :func:`halt_scan`'s and
    :func:`rules`' kernels.  ``angles`` (b,) are not empty; ``bound`` (m,)
    is each row's goal distance where rules 2-4 look no farther (inf: no bound).
    """
    m = len(ranges)
    turn, halt, rule = np.empty(m), np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.int64)
    p = params
    _rows_kernel()(np.ascontiguousarray(ranges, dtype=float),
                   np.ascontiguousarray(angles, dtype=float),
                   np.ascontiguousarray(goal_turn, dtype=float),
                   np.ascontiguousarray(stopping, dtype=float),
                   np.ascontiguousarray(speed_fraction, dtype=float),
                   np.ascontiguousarray(bound, dtype=float), float(range_min),
                   float(range_max), float(p.halt_distance), float(p.clearance),
                   p.side_max_angle, p.front_half_angle,
                   p.front_distance, p.sector_width, p.corridor_half_width,
                   p.corridor_min_angle, p.corridor_max_angle, p.side_distance,
                   p.side_min_angle, p.min_turn, p.max_turn, turn, halt, rule)
    return turn, halt, rule


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """
    Compile the kernels now (or load them from numba's cache), not in a control step.

    The first call of a kernel compiles it, a few seconds with an empty
    cache; :class:`consensus_agent.behaviours.Agent` calls this when it is
    built, so that a robot's first control step is not the one that waits.
    Once per process: later calls return at once.
    """
    from consensus_agent.scenario import AvoidanceParams
    scan = np.array([1.0, np.inf, 50.0])
    angles = np.array([-0.5, 0.0, 0.5])
    r = halt_scan(scan, angles, 0.0, 300.0, 5.0, 0.0, 0.0, 0.0, 1.5)[0]
    rules(r, angles, 0.1, True, (-0.6, 0.4), 0.1, AvoidanceParams())


def halt_scan(ranges, angles, range_min: float, range_max: float, halt_distance: float,
              stopping: float, clearance: float, speed_fraction: float,
              side_max_angle: float):
    """
    Return (valid ranges, nearest in reach, max, min angle in reach, view).

    The valid ranges are :func:`consensus_agent.avoidance.valid_ranges`; a
    reading is in reach as :func:`consensus_agent.avoidance.in_halt_reach`
    says, and the nearest is its index (-1: none); the angles are the
    extremes of the readings in reach (-inf / inf when there are none), the
    view (low, high) those of all ``angles``.
    """
    r, nearest, a_max, a_min, low, high = jit(_halt_scan)(
        np.ascontiguousarray(ranges, dtype=float), np.ascontiguousarray(angles, dtype=float),
        float(range_min), float(range_max), float(halt_distance), float(stopping),
        float(clearance), float(speed_fraction), float(side_max_angle))
    return r, nearest, a_max, a_min, (low, high)


def rules(r: np.ndarray, angles: np.ndarray, shift: float, wrap: bool, view: tuple,
          prefer: float, params):
    """
    Return (rule, turn) of rules 2-4 in the frame turned by ``shift``.

    The frame's beam angles are ``avoidance._wrap(angles - shift)`` where
    ``wrap`` (else ``angles`` as they are); ``view`` is that frame's span.
    The same as ``avoidance._rules(r, rel, view, prefer, params)``.
    """
    p = params
    return jit(_rules)(r, np.ascontiguousarray(angles, dtype=float), float(shift), bool(wrap),
                       float(view[0]), float(view[1]), float(prefer), p.front_half_angle,
                       p.front_distance, p.sector_width, p.corridor_half_width,
                       p.corridor_min_angle, p.corridor_max_angle, p.side_distance,
                       p.side_min_angle, p.side_max_angle, p.min_turn, p.max_turn)


__all__ = ['avoid_rows', 'halt_scan', 'rules', 'warm_up']
