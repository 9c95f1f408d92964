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
reordered arithmetic), so every range is equal to the bit to the numpy one.
Only what can matter is cast: the edges of the walls and obstacles whose
bounding box lies within range and the discs of the robots within range, as
:class:`consensus_sim.culling.SubsetLaser` culls a large fleet, and each disc
only on the beams whose direction can touch it; what is left out could only
give readings beyond ``range_max`` or none.  :func:`first_contacts` is the
contact rule's search for each pair's first contact in a step
(``ContactSolver._first_contacts``: conservative advancement along the exact
arcs), pair by pair: numpy batches the pairs, but each
pair's search depends on that pair alone, so the loop gives the same
fractions.  :func:`broad_phase` (the contact rule's candidate pairs) and
:func:`plant` (the bases' step) give numpy's pairs and states;
:func:`beam_directions` (the beams' cosines and sines, one ``sincos`` each),
:func:`neighbour_offsets` (the judge's sums over the adjacency) and
:func:`hold_slots` (the vectorised path's zero-order hold per link) give
numpy's numbers.
``test/test_kernels.py`` holds both equal on the shipped
scenarios and on generated arenas, step for step on crowded steps, and whole
runs equal mode for mode and position for position.

numba is optional (the ``fast`` extra); :mod:`consensus_agent.compiled`
decides whether the kernels run (``CONSENSUS_KERNELS``).  They compile on
first use (a few seconds with an empty cache) and are cached beside this module, or
in numba's user cache where that is not writable.
"""

import functools
import math
from typing import NamedTuple

from consensus_agent.compiled import (CHOICES, compiled_available, describe, ENV, jit,
                                      use_compiled)
import numpy as np


def _cast_scan(scanners, rows, cos_b, sin_b, edges, boxes, centres, settings,
               spans):                                                # pragma: no cover
    # (numba compiles this; coverage sees only the numpy path of the tests)
    fov_low, spacing, reach, disc_reach, radius, range_max = (
        settings[0], settings[1], settings[2], settings[3], settings[4], settings[5])
    m, beams = cos_b.shape
    out = np.empty((m, beams))
    r2 = radius * radius
    disc2 = disc_reach * disc_reach
    last = beams - 1
    windows = spacing > 0.0 and math.isfinite(spacing)
    near = np.empty(boxes.shape[0], dtype=np.bool_)
    vs = np.empty(edges.shape[0], dtype=np.int64)
    hs = np.empty(edges.shape[0], dtype=np.int64)
    os_ = np.empty(edges.shape[0], dtype=np.int64)
    for i in range(m):
        own = rows[i]
        oxi = scanners[own, 0]
        oyi = scanners[own, 1]
        # The row's own world: its groups, edges and discs (one span for every row
        # when spans has one row; a row per scan when arenas are cast together).
        span = spans[i] if spans.shape[0] > 1 else spans[0]
        # The cull (SubsetLaser._static): only the groups of edges whose bounding
        # box is within reach; whatever it leaves out lies beyond range_max (inf).
        for g in range(span[0], span[1]):
            gap_x = max(max(boxes[g, 0] - oxi, oxi - boxes[g, 1]), 0.0)
            gap_y = max(max(boxes[g, 2] - oyi, oyi - boxes[g, 3]), 0.0)
            near[g] = math.hypot(gap_x, gap_y) <= reach
        nv = 0
        nh = 0
        no = 0
        for s in range(span[2], span[3]):
            if near[int(edges[s, 1])]:
                if edges[s, 0] == 0.0:
                    vs[nv] = s
                    nv += 1
                elif edges[s, 0] == 1.0:
                    hs[nh] = s
                    nh += 1
                else:
                    os_[no] = s
                    no += 1
        for k in range(beams):
            dx = cos_b[i, k]
            dy = sin_b[i, k]
            best = math.inf
            # cast_axis_aligned: vertical rows (x, y_low, y_high) ...
            for q in range(nv):
                s = vs[q]
                t = (edges[s, 2] - oxi) / dx
                at = oyi + t * dy
                if t >= 0.0 and at >= edges[s, 3] and at <= edges[s, 4] and t < best:
                    best = t
            # ... and horizontal rows (y, x_low, x_high).
            for q in range(nh):
                s = hs[q]
                t = (edges[s, 2] - oyi) / dy
                at = oxi + t * dx
                if t >= 0.0 and at >= edges[s, 3] and at <= edges[s, 4] and t < best:
                    best = t
            # cast_segments: any other edge.
            for q in range(no):
                s = os_[q]
                ax = edges[s, 2]
                ay = edges[s, 3]
                sx = edges[s, 4] - ax
                sy = edges[s, 5] - ay
                qx = ax - oxi
                qy = ay - oyi
                denom = dx * sy - dy * sx
                t = (qx * sy - qy * sx) / denom
                u = (qx * dy - qy * dx) / denom
                if t >= 0.0 and u >= 0.0 and u <= 1.0 and t < best:
                    best = t
            out[i, k] = best
        # cast_discs: the other robots within disc_reach, each only on the beams
        # whose direction can touch it (SubsetLaser._windows: the disc's angular
        # half-width around its bearing, a beam of margin each side, the three
        # turns of a full circle); the beams left out cannot touch it.
        for j in range(span[4], span[5]):
            fx = oxi - centres[j, 0]
            fy = oyi - centres[j, 1]
            if j == own or not fx * fx + fy * fy <= disc2:
                continue
            c = fx * fx + fy * fy - r2
            low0, high0, low1, high1, low2, high2 = 0, last, 1, 0, 1, 0
            if windows:
                bx = centres[j, 0] - oxi
                by = centres[j, 1] - oyi
                dist = math.hypot(bx, by)
                full = dist <= radius + 1e-6
                rel = (math.atan2(by, bx) - scanners[own, 2] + math.pi) % (2.0 * math.pi) \
                    - math.pi
                half = math.asin(min(1.0, radius / (1.0 if full else dist)))
                if not full:
                    low0 = int(math.floor((rel - half - fov_low) / spacing)) - 1
                    high0 = int(math.ceil((rel + half - fov_low) / spacing)) + 1
                    turn = 2.0 * math.pi
                    low1 = int(math.floor((rel - turn - half - fov_low) / spacing)) - 1
                    high1 = int(math.ceil((rel - turn + half - fov_low) / spacing)) + 1
                    low2 = int(math.floor((rel + turn - half - fov_low) / spacing)) - 1
                    high2 = int(math.ceil((rel + turn + half - fov_low) / spacing)) + 1
            for low, high in ((low0, high0), (low1, high1), (low2, high2)):
                for k in range(max(low, 0), min(high, last) + 1):
                    dx = cos_b[i, k]
                    dy = sin_b[i, k]
                    fd = dx * fx + dy * fy
                    disc = fd * fd - c
                    if disc >= 0.0:
                        t = -fd - math.sqrt(disc)
                        if t >= 0.0 and t < out[i, k]:
                            out[i, k] = t
        for k in range(beams):
            if out[i, k] > range_max:
                out[i, k] = math.inf
    return out


def _beam_directions(headings, angles, cos_b, sin_b):              # pragma: no cover
    # numpy's cos(h + a) and sin(h + a), the sum rounded first as numpy rounds it.
    # In one loop the compiler takes both from one sincos call: the C library's
    # values (numpy's here), for less than two thirds of numpy's time.
    for i in range(headings.shape[0]):
        h = headings[i]
        for k in range(angles.shape[0]):
            b = h + angles[k]
            cos_b[i, k] = math.cos(b)
            sin_b[i, k] = math.sin(b)


def beam_directions(headings: np.ndarray, angles: np.ndarray) -> tuple:
    """
    Return (cos, sin) (m, beams) of the beams ``headings[:, None] + angles[None, :]``, compiled.

    Equal to the bit to ``np.cos`` and ``np.sin`` of that sum where numpy's
    cosine and sine are the C library's, as on this project's machines
    (``test/test_kernels.py`` checks it); the laser's directions cost less
    than two thirds of numpy's time this way.
    """
    headings = np.ascontiguousarray(headings, dtype=float).reshape(-1)
    angles = np.ascontiguousarray(angles, dtype=float).reshape(-1)
    cos_b = np.empty((len(headings), len(angles)))
    sin_b = np.empty((len(headings), len(angles)))
    jit(_beam_directions)(headings, angles, cos_b, sin_b)
    return cos_b, sin_b


def _neighbour_offsets(states, cols, weights, starts, per_row, dx, dy):  # pragma: no cover
    # outcome.true_radii's sparse sum: each row's weighted positions added one
    # after the other in the edges' order, from the first, as its numpy rounds
    # add them; then divided by the row's weight, less the robot's position.
    ends = np.empty(starts.shape[0], dtype=np.int64)
    ends[:-1] = starts[1:]
    ends[-1] = cols.shape[0]
    for k in range(states.shape[0]):
        for i in range(starts.shape[0]):
            e = starts[i]
            j = cols[e]
            sx = states[k, j, 0] * weights[e]
            sy = states[k, j, 1] * weights[e]
            for e in range(starts[i] + 1, ends[i]):
                j = cols[e]
                sx = sx + states[k, j, 0] * weights[e]
                sy = sy + states[k, j, 1] * weights[e]
            dx[k, i] = sx / per_row[i] - states[k, i, 0]
            dy[k, i] = sy / per_row[i] - states[k, i, 1]


def neighbour_offsets(states: np.ndarray, cols: np.ndarray, weights: np.ndarray,
                      starts: np.ndarray, per_row: np.ndarray) -> tuple:
    """
    Return (dx, dy) (K, n): each robot's offset to its neighbours' weighted mean, compiled.

    :func:`consensus_sim.outcome.true_radii`'s sum over the adjacency's edges
    (``cols`` and ``weights`` of its nonzero entries row by row, ``starts``
    each row's first, every row with one at least; ``per_row`` its weight),
    for ``states`` (K, n, >= 2), in the order of additions of its numpy
    path: equal to it to the bit (``test/test_outcome.py``).
    """
    k, n = states.shape[0], states.shape[1]
    dx, dy = np.empty((k, n)), np.empty((k, n))
    jit(_neighbour_offsets)(np.ascontiguousarray(states, dtype=float),
                            np.ascontiguousarray(cols, dtype=np.int64),
                            np.ascontiguousarray(weights, dtype=float),
                            np.ascontiguousarray(starts, dtype=np.int64),
                            np.ascontiguousarray(per_row, dtype=float), dx, dy)
    return dx, dy


def _hold_slots(ring_open, ring_stamp, limit, k, found, slot):     # pragma: no cover
    # vectorised.hold_slots link by link: back from step k's slot, the first
    # open sample stamped at most the link's limit.
    ring = ring_stamp.shape[0]
    for e in range(ring_open.shape[1]):
        found[e] = False
        slot[e] = 0
        for lag in range(min(k, ring)):
            s = (k - 1 - lag) % ring
            if ring_open[s, e] and ring_stamp[s] <= limit[e]:
                found[e] = True
                slot[e] = s
                break


def hold_slots(ring_open: np.ndarray, ring_stamp: np.ndarray, limit: np.ndarray,
               k: int) -> tuple:
    """Return :func:`consensus_sim.vectorised.hold_slots`' (found, slot), compiled."""
    links = ring_open.shape[1]
    found, slot = np.empty(links, dtype=np.bool_), np.empty(links, dtype=np.int64)
    jit(_hold_slots)(np.ascontiguousarray(ring_open, dtype=np.bool_),
                     np.ascontiguousarray(ring_stamp, dtype=float),
                     np.ascontiguousarray(limit, dtype=float), int(k), found, slot)
    return found, slot


class ScanEdges(NamedTuple):
    """The walls' and obstacles' edges as the compiled cast takes them (make once per world)."""

    #: (E, 6): kind (0 vertical: x, y_low, y_high; 1 horizontal: y, x_low,
    #: x_high; 2 any other: x0, y0, x1, y1), group, then the edge's numbers.
    table: np.ndarray
    #: (G, 4): each group's bounding box (x_low, x_high, y_low, y_high).
    boxes: np.ndarray


def scan_edges(vertical: np.ndarray, horizontal: np.ndarray, oblique: np.ndarray) -> ScanEdges:
    """Return edges split as :func:`consensus_sim.world.split_axis_aligned` does, one group."""
    return grouped_scan_edges([(vertical, horizontal, oblique)],
                              np.array([[-math.inf, math.inf, -math.inf, math.inf]]))


def grouped_scan_edges(groups, boxes: np.ndarray) -> ScanEdges:
    """
    Return edges in groups as the compiled cast takes them.

    ``groups`` is a list of (vertical, horizontal, oblique) as
    :func:`consensus_sim.world.split_axis_aligned` gives them, ``boxes`` (G,
    4) each group's bounding box (x_low, x_high, y_low, y_high): a scan
    casts against a group only when its origin is within the reach given to
    :func:`cast_scan` of that box.
    """
    rows = []
    for g, parts in enumerate(groups):
        for kind, (part, width) in enumerate(zip(parts, (3, 3, 4))):
            part = np.asarray(part, dtype=float).reshape(-1, width)
            block = np.zeros((len(part), 6))
            block[:, 0], block[:, 1], block[:, 2:2 + width] = kind, g, part
            rows.append(block)
    table = np.concatenate(rows) if rows else np.zeros((0, 6))
    return ScanEdges(np.ascontiguousarray(table),
                     np.ascontiguousarray(boxes, dtype=float).reshape(-1, 4))


def cast_settings(radius: float, range_max: float, reach: float = math.inf,
                  disc_reach: float = math.inf, fov_low: float = 0.0,
                  spacing: float = 0.0) -> np.ndarray:
    """
    Return the compiled cast's numbers, as :func:`cast_scan` takes them.

    Ranges above ``range_max`` are ``inf``.  The cull, for large fleets: a
    scan casts against the groups of edges whose box lies within ``reach``
    of its origin and the discs whose centre lies within ``disc_reach``;
    both must be beyond ``range_max`` of anything they leave out (the
    defaults cull nothing).  Where the beams are evenly spaced, ``fov_low``
    (the first beam's angle from the heading) and ``spacing`` let a disc be
    cast only on the beams that can touch it (spacing 0: on every beam).
    """
    return np.array([fov_low, spacing, reach, disc_reach, radius, range_max], dtype=float)


def cast_scan(scanners: np.ndarray, rows: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray,
              edges: ScanEdges, centres: np.ndarray, settings: np.ndarray,
              spans: np.ndarray = None) -> np.ndarray:
    """
    Return the ranges (m, beams) of the scans of robots ``rows`` (m,), compiled.

    ``scanners`` (n, 3) are every robot's scanner (x, y, heading), ``rows``
    the robots whose scans are cast (each does not see its own disc), ``cos_b``
    and ``sin_b`` (m, beams) their beams' direction cosines; ``edges`` from
    :func:`scan_edges` or :func:`grouped_scan_edges`; ``centres`` (n, 2)
    every robot's disc; ``settings`` from :func:`cast_settings`.  ``spans``
    (m, 6) int64, for several worlds cast at once (:func:`joined_scan_edges`):
    each scan's groups, edges and discs as [first group, end, first edge,
    end, first disc, end); default: all of them for every scan.  The arrays
    must be C-contiguous (``rows`` and ``spans`` int64, the others float).
    """
    if spans is None:
        spans = np.array([[0, len(edges.boxes), 0, len(edges.table), 0, len(centres)]],
                         dtype=np.int64)
    return jit(_cast_scan)(scanners, rows, cos_b, sin_b, edges.table, edges.boxes, centres,
                           settings, spans)


def joined_scan_edges(parts) -> tuple:
    """
    Return the edges of several worlds as one table, and each world's spans in it.

    ``parts`` is a list of :class:`ScanEdges`; returns (``ScanEdges``, (k, 4)
    int64 of [first group, end, first edge, end) per world), the group
    numbers of each world's edges moved past the groups before it.
    """
    tables, boxes, spans = [], [], []
    groups = edges = 0
    for part in parts:
        table = np.array(part.table, dtype=float, copy=True)
        table[:, 1] += groups
        tables.append(table)
        boxes.append(part.boxes)
        spans.append((groups, groups + len(part.boxes), edges, edges + len(table)))
        groups += len(part.boxes)
        edges += len(table)
    joined = ScanEdges(np.ascontiguousarray(np.concatenate(tables).reshape(-1, 6)),
                       np.ascontiguousarray(np.concatenate(boxes).reshape(-1, 4)))
    return joined, np.array(spans, dtype=np.int64).reshape(-1, 4)


def _first_contacts(robot_kind, a, b, start, x0, y0, phi0, v0, v1, omega, period, stop,
                    reach, curve, segments, radius, touch, near, max_rounds):  # pragma: no cover
    # ContactSolver._first_contacts pair by pair: in numpy every pair's search runs
    # on its own (the arrays only batch them), so a loop over pairs gives the same
    # fractions; each expression is numpy's, operand by operand.
    m = a.shape[0]
    out = np.full(m, np.inf)
    probe = np.full(m, np.inf)
    forced = np.zeros(m, dtype=np.bool_)
    approach = -1e-12 * max(1.0, radius)

    def at(r, s):
        """Return the position and velocity (per fraction) of robot r at s (Motion.at)."""
        frozen = s >= stop[r]
        t = min(s, stop[r])
        tau = t * period
        u1 = (v1[r] - v0[r]) / period
        wt = omega[r] * tau
        small = abs(wt) < 1e-3
        p0 = phi0[r]
        c0 = math.cos(p0)
        n0 = math.sin(p0)
        if small:
            m0 = v0[r] * tau + u1 * tau * tau / 2.0
            m1 = v0[r] * tau * tau / 2.0 + u1 * math.pow(tau, 3.0) / 3.0
            m2 = v0[r] * math.pow(tau, 3.0) / 3.0 + u1 * math.pow(tau, 4.0) / 4.0
            w2 = omega[r] * omega[r] / 2.0
            dx = c0 * m0 - omega[r] * n0 * m1 - w2 * c0 * m2
            dy = n0 * m0 + omega[r] * c0 * m1 - w2 * n0 * m2
        else:
            w = omega[r]
            phi1 = p0 + w * tau
            vt = v0[r] + u1 * tau
            mid = p0 + 0.5 * w * tau
            sin_half = math.sin(0.5 * w * tau)
            dx = (vt * math.sin(phi1) - v0[r] * n0) / w - \
                2.0 * u1 * math.sin(mid) * sin_half / (w * w)
            dy = (-vt * math.cos(phi1) + v0[r] * c0) / w + \
                2.0 * u1 * math.cos(mid) * sin_half / (w * w)
        x = x0[r] + dx
        y = y0[r] + dy
        if frozen:
            return x, y, 0.0, 0.0
        v = v0[r] + (v1[r] - v0[r]) * t
        phi = p0 + omega[r] * tau
        return x, y, period * v * math.cos(phi), period * v * math.sin(phi)

    def gap_rate(k, s):
        """Return the pair's gap and its rate at fraction s (ContactSolver._gaps)."""
        ax, ay, avx, avy = at(a[k], s)
        if robot_kind:
            bx, by, bvx, bvy = at(b[k], s)
            rx = bx - ax
            ry = by - ay
            dist = math.hypot(rx, ry)
            safe = dist if dist > 0.0 else 1.0
            nx = rx / safe
            ny = ry / safe
            return dist - 2.0 * radius, (bvx - avx) * nx + (bvy - avy) * ny
        e = b[k]
        sx0 = segments[e, 0]
        sy0 = segments[e, 1]
        dx = segments[e, 2] - sx0
        dy = segments[e, 3] - sy0
        t = ((ax - sx0) * dx + (ay - sy0) * dy) / (dx * dx + dy * dy)
        t = min(max(t, 0.0), 1.0)
        cx = sx0 + t * dx - ax
        cy = sy0 + t * dy - ay
        dist = math.hypot(cx, cy)
        safe = dist if dist > 0.0 else 1.0
        nx = cx / safe
        ny = cy / safe
        return dist - radius, -(avx * nx + avy * ny)

    def clamp(k, si, nxt):
        """Return ``nxt`` not past a stop fraction of the pair (a velocity jumps there), <= 1."""
        if si < stop[a[k]] and nxt > stop[a[k]]:
            nxt = stop[a[k]]
        if robot_kind and si < stop[b[k]] and nxt > stop[b[k]]:
            nxt = stop[b[k]]
        return min(nxt, 1.0)

    for k in range(m):
        ra = a[k]
        rb = b[k] if robot_kind else -1
        s = start
        finished = False
        for _ in range(max_rounds):
            si = s
            gap, rate = gap_rate(k, si)
            moving_a = si < stop[ra]
            lipschitz = reach[ra] if moving_a else 0.0
            bend = curve[ra] if moving_a else 0.0
            if robot_kind:
                moving_b = si < stop[rb]
                lipschitz = lipschitz + (reach[rb] if moving_b else 0.0)
                bend = bend + (curve[rb] if moving_b else 0.0)
            mm = bend + lipschitz * lipschitz / near
            hit = gap <= touch and rate < approach
            if hit:
                out[k] = si
                probe[k] = si
            g = max(gap, 0.0)
            if mm > 0.0:
                h = (rate + math.sqrt(rate * rate + 2.0 * mm * g)) / mm
            elif rate < 0.0:
                h = g / -rate
            else:
                h = math.inf
            nxt = clamp(k, si, si + h)
            if not hit and gap <= touch and lipschitz > 0.0 and si < 1.0:
                floor = math.sqrt(2.0 * touch / mm) if mm > 0.0 else math.inf
                if not math.isfinite(floor):
                    floor = 1.0
                ahead = clamp(k, si, si + floor)
                gap_ahead, _ = gap_rate(k, ahead)
                if gap_ahead < gap:
                    hit = True
                    out[k] = si
                    probe[k] = ahead
                    nxt = si
                else:
                    nxt = max(nxt, ahead)
            done = hit or si >= 1.0 or lipschitz == 0.0
            stuck = not done and nxt <= si
            if stuck:
                out[k] = si
                probe[k] = si
                forced[k] = True
            s = nxt
            if done or stuck:
                finished = True
                break
        if not finished:
            out[k] = s
            probe[k] = s
            forced[k] = True
    return out, probe, forced


def first_contacts(robot_kind: bool, a: np.ndarray, b: np.ndarray, start: float, motion,
                   segments: np.ndarray, radius: float, touch: float, near: float,
                   max_rounds: int):
    """
    Return ``ContactSolver._first_contacts`` (first, probe, forced), compiled.

    ``motion`` is the step's :class:`consensus_sim.contacts.Motion`; ``a``
    and ``b`` the pairs (robot and robot, or robot and edge of ``segments``).
    """
    f = np.ascontiguousarray
    return jit(_first_contacts)(
        bool(robot_kind), f(a, dtype=np.int64), f(b, dtype=np.int64), float(start),
        f(motion.x0, dtype=float), f(motion.y0, dtype=float), f(motion.phi0, dtype=float),
        f(motion.v0, dtype=float), f(motion.v1, dtype=float), f(motion.omega, dtype=float),
        float(motion.period), f(motion.stop, dtype=float), f(motion.reach(), dtype=float),
        f(motion.curvature_bound(), dtype=float), f(segments, dtype=float), float(radius),
        float(touch), float(near), int(max_rounds))


def _broad_phase(x0, y0, reach, ex0, ey0, edx, edy, length2, radius, touch, robots,
                 ri, rj, si, sc):  # pragma: no cover
    # ContactSolver._robot_pairs and _static_pairs, each test numpy's expression
    # operand by operand.  Robot pairs: a sweep along x (a pair of robots
    # farther apart in x than any pair's limit cannot pass), then sorted into
    # numpy's order (np.triu_indices); robot-edge pairs in np.nonzero's order.
    n = x0.shape[0]
    count_r = 0
    if robots:
        top = 0.0
        for i in range(n):
            if reach[i] > top:
                top = reach[i]
        window = (2.0 * radius + 2.0 * top + touch) * (1.0 + 1e-9) + 1e-9
        order = np.argsort(x0)
        for a in range(n):
            first = order[a]
            for b in range(a + 1, n):
                second = order[b]
                if x0[second] - x0[first] > window:
                    break
                i = min(first, second)
                j = max(first, second)
                if reach[i] > 0.0 or reach[j] > 0.0:
                    d = math.hypot(x0[i] - x0[j], y0[i] - y0[j])
                    if d <= 2.0 * radius + reach[i] + reach[j] + touch:
                        ri[count_r] = i
                        rj[count_r] = j
                        count_r += 1
        keys = np.empty(count_r, dtype=np.int64)
        for q in range(count_r):
            keys[q] = ri[q] * n + rj[q]
        keys = np.sort(keys)
        for q in range(count_r):
            ri[q] = keys[q] // n
            rj[q] = keys[q] % n
    count_s = 0
    for i in range(n):
        if reach[i] > 0.0:
            px, py = x0[i], y0[i]
            limit = radius + reach[i] + touch
            for e in range(ex0.shape[0]):
                t = ((px - ex0[e]) * edx[e] + (py - ey0[e]) * edy[e]) / length2[e]
                t = min(max(t, 0.0), 1.0)
                if math.hypot(ex0[e] + t * edx[e] - px, ey0[e] + t * edy[e] - py) <= limit:
                    si[count_s] = i
                    sc[count_s] = e
                    count_s += 1
    return count_r, count_s


def broad_phase(x0: np.ndarray, y0: np.ndarray, reach: np.ndarray, edges: tuple,
                radius: float, touch: float) -> tuple:
    """
    Return the contact rule's candidate pairs: (robot i, robot j), (robot, edge).

    ``x0``, ``y0`` and ``reach`` (n,) are the robots' start positions and how
    far each can get within the step, ``edges`` the walls' and obstacles'
    (x0, y0, dx, dy, dx^2 + dy^2), each (m,) contiguous.  The pairs are those of
    ``ContactSolver._robot_pairs`` and ``_static_pairs``, in their order, for
    a fleet of any size (a sweep along x finds the robot pairs).
    """
    n, m = len(x0), len(edges[0])
    ri = np.empty(n * (n - 1) // 2, dtype=np.int64)
    rj = np.empty_like(ri)
    si = np.empty(n * m, dtype=np.int64)
    sc = np.empty_like(si)
    count_r, count_s = jit(_broad_phase)(
        np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(y0, dtype=float),
        np.ascontiguousarray(reach, dtype=float), *edges, float(radius), float(touch), n > 1,
        ri, rj, si, sc)
    return (ri[:count_r], rj[:count_r]), (si[:count_s], sc[:count_s])


def _plant(states, commands, halt, accel, decel, v_min, v_max, omega_max, period,
           v_new, omega_new, proposed):  # pragma: no cover
    # Bases.apply's loop: model.limit_command, then model.step (with
    # _displacement and geometry.wrap_angle), robot by robot, each expression
    # Python's: ``s ** 3`` is a pow() in Python, so it is one here.
    def clip(value, low, high):
        """Clamp to [low, high] as consensus_agent.model.clip does."""
        return low if value < low else high if value > high else value

    dv_max = max(accel, decel) * period
    s = period
    for i in range(states.shape[0]):
        x, y, phi, v = states[i, 0], states[i, 1], states[i, 2], states[i, 3]
        if halt[i]:
            vn, wn = 0.0, 0.0
        else:
            vc, wc = commands[i, 0], commands[i, 1]
            if not (math.isfinite(vc) and math.isfinite(wc)):
                vc, wc = 0.0, 0.0
            vn = clip(clip(vc, v - dv_max, v + dv_max), v_min, v_max)
            wn = clip(wc, -omega_max, omega_max)
        u1 = (vn - v) / period
        if abs(wn * s) < 1e-3:
            m0 = v * s + u1 * s * s / 2.0
            m1 = v * s * s / 2.0 + u1 * math.pow(s, 3.0) / 3.0
            m2 = v * math.pow(s, 3.0) / 3.0 + u1 * math.pow(s, 4.0) / 4.0
            c, n = math.cos(phi), math.sin(phi)
            w2 = wn * wn / 2.0
            dx = c * m0 - wn * n * m1 - w2 * c * m2
            dy = n * m0 + wn * c * m1 - w2 * n * m2
        else:
            phi1 = phi + wn * s
            v1 = v + u1 * s
            inv_w, inv_w2 = 1.0 / wn, 1.0 / (wn * wn)
            mid, sin_half = phi + 0.5 * wn * s, math.sin(0.5 * wn * s)
            dx = (v1 * math.sin(phi1) - v * math.sin(phi)) * inv_w \
                - 2.0 * u1 * math.sin(mid) * sin_half * inv_w2
            dy = (-v1 * math.cos(phi1) + v * math.cos(phi)) * inv_w \
                + 2.0 * u1 * math.cos(mid) * sin_half * inv_w2
        wrapped = (phi + wn * period + math.pi) % (2.0 * math.pi) - math.pi
        v_new[i], omega_new[i] = vn, wn
        proposed[i, 0] = x + dx
        proposed[i, 1] = y + dy
        proposed[i, 2] = wrapped if wrapped < math.pi else -math.pi
        proposed[i, 3] = vn
        proposed[i, 4] = wn


def plant(states: np.ndarray, commands: np.ndarray, halt: np.ndarray, limits,
          period: float):
    """
    Return (v, omega, proposed) of every base's step before the contact rule.

    The loop of :meth:`consensus_sim.bases.Bases.apply`, compiled: each
    command (``commands`` (n, 2)) limited by
    :func:`consensus_agent.model.limit_command` (a robot with ``halt[i]``
    stops), then stepped by :func:`consensus_agent.model.step` from
    ``states`` (n, 5); ``proposed`` (n, 5) are the states it reaches.
    """
    n = len(states)
    v_new, omega_new, proposed = np.empty(n), np.empty(n), np.empty((n, 5))
    jit(_plant)(np.ascontiguousarray(states, dtype=float),
                np.ascontiguousarray(commands, dtype=float).reshape(n, 2),
                np.ascontiguousarray(halt, dtype=np.bool_), float(limits.accel),
                float(limits.decel), float(limits.v_min), float(limits.v_max),
                float(limits.omega_max), float(period), v_new, omega_new, proposed)
    return v_new, omega_new, proposed


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """
    Compile the kernels now (or load them from numba's cache), not in a step.

    :class:`consensus_sim.culling.SubsetLaser` and
    :class:`consensus_sim.contacts.ContactSolver` call this when they are
    made, so that a simulator's first steps do not wait for the compiler.
    Once per process: later calls return at once.
    """
    jit(_first_contacts)(
        True, np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64), 0.0,
        np.array([0.0, 3.0]), np.zeros(2), np.zeros(2), np.ones(2), np.ones(2), np.zeros(2),
        0.2, np.ones(2), np.full(2, 0.2), np.zeros(2), np.zeros((1, 4)), 1.0, 1e-9, 1.0, 4)
    from consensus_agent.scenario import MotionLimits
    square = tuple(np.array(a, dtype=float) for a in ((0, 1), (0, 0), (1, 0), (0, 1), (1, 1)))
    broad_phase(np.array([0.5, 0.7]), np.array([0.5, 0.5]), np.array([0.1, 0.0]), square,
                0.1, 1e-9)
    plant(np.zeros((2, 5)), np.ones((2, 2)), np.array([False, True]),
          MotionLimits(2.0, -2.0, 0.1, 0.5, 0.5), 0.2)
    beam_directions(np.zeros(1), np.zeros(2))
    hold_slots(np.ones((2, 1), dtype=bool), np.zeros(2), np.zeros(1), 1)
    neighbour_offsets(np.zeros((1, 2, 5)), np.array([1, 0]), np.ones(2), np.array([0, 1]),
                      np.ones(2))
    cast_scan(np.zeros((2, 3)), np.zeros(1, dtype=np.int64), np.ones((1, 2)),
              np.zeros((1, 2)), scan_edges(np.zeros((1, 3)), np.zeros((0, 3)),
                                           np.zeros((0, 4))),
              np.zeros((2, 2)), cast_settings(1.0, 10.0))


__all__ = ['beam_directions', 'broad_phase', 'cast_scan', 'cast_settings', 'CHOICES',
           'compiled_available', 'describe', 'ENV', 'first_contacts', 'grouped_scan_edges',
           'hold_slots', 'joined_scan_edges', 'neighbour_offsets', 'plant', 'scan_edges',
           'ScanEdges', 'use_compiled', 'warm_up']
