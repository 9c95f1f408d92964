"""
Culled geometry for large fleets: the world's tests, only where they can matter.

Above ``BRUTE_FORCE_ROBOTS`` robots (below it the functions of
:mod:`consensus_sim.world` run on all robots at once): the laser casts each
wall, and each obstacle's edges, only for the robots within ``range_max`` of
its bounding box, and other robots' discs only for pairs within ``range_max +
radius`` (a uniform grid of cells of that size) and only for the beams whose
direction can touch the disc (an angular window around its bearing, one beam
of margin each side), scattered into the ranges with ``np.minimum.at``.  The
zone and obstacle tests look only at the polygons whose padded bounding box
holds the point (:class:`CulledPolygons`, :class:`CulledBlocked`), and robot
contacts use a grid of cells of one diameter.  Every value that is kept is
computed by the same formula as in :mod:`consensus_sim.world` and
:mod:`consensus_agent.geometry`, so the results are equal to the bit; culled
candidates could only give readings beyond ``range_max`` (reported as ``inf``
anyway), an even crossing count or a distance above the radius.

The vectorised batch path and :class:`consensus_sim.bases.Bases` (the
per-agent batch path and the simulator node) use them.
"""

import functools
import math
from typing import Callable, Tuple

from consensus_agent.geometry import polygon_edges
from consensus_agent.laser import has_offset, laser_origins
from consensus_sim import kernels
from consensus_sim.world import (cast_axis_aligned, cast_segments, split_axis_aligned, World)
import numpy as np

#: Below this many robots every pair is a candidate (no grid).
BRUTE_FORCE_ROBOTS = 48

_TWO_PI = 2.0 * math.pi


def wrap_rel(a):
    """Return :func:`consensus_agent.avoidance._wrap` (numpy's pi, no -pi fix)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


# --- neighbour search ---------------------------------------------------------------------

def grid_candidates(query: np.ndarray, points: np.ndarray,
                    cell: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return candidate pairs (q, j): ``points[j]`` in the 3 x 3 cells around ``query[q]``.

    A uniform grid of ``cell``-sized cells; every pair closer than ``cell``
    is among the candidates (a superset: the caller filters by distance).
    """
    if not len(query) or not len(points):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    origin = np.minimum(query.min(axis=0), points.min(axis=0))
    cp = np.floor((points - origin) / cell).astype(np.int64)
    cq = np.floor((query - origin) / cell).astype(np.int64)
    stride = int(max(cp[:, 1].max(), cq[:, 1].max())) + 3
    keys = (cp[:, 0] + 1) * stride + (cp[:, 1] + 1)
    order = np.argsort(keys, kind='stable')
    sorted_keys = keys[order]
    qkeys = (cq[:, 0] + 1) * stride + (cq[:, 1] + 1)
    q_parts, starts, counts = [], [], []
    q_index = np.arange(len(query))
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            k = qkeys + dx * stride + dy
            lo = np.searchsorted(sorted_keys, k, side='left')
            hi = np.searchsorted(sorted_keys, k, side='right')
            hit = hi > lo
            q_parts.append(q_index[hit])
            starts.append(lo[hit])
            counts.append(hi[hit] - lo[hit])
    q_all = np.concatenate(q_parts)
    start = np.concatenate(starts)
    count = np.concatenate(counts)
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    first = np.cumsum(count) - count
    offsets = np.arange(total) - np.repeat(first, count)
    j = order[np.repeat(start, count) + offsets]
    return np.repeat(q_all, count), j


def robot_contacts_fast(world: World, pos: np.ndarray) -> set:
    """
    Return :meth:`consensus_sim.world.World.robot_contacts` via cell lists.

    The same pairs (i < j, distance < 2 radius, distance by the same
    ``np.hypot`` of ``pos[i] - pos[j]``), built into the set in the same
    (row-major) order.
    """
    n = len(pos)
    if n <= BRUTE_FORCE_ROBOTS:
        return world.robot_contacts(pos)
    limit = 2.0 * world.radius
    i, j = grid_candidates(pos, pos, limit)
    keep = i < j
    i, j = i[keep], j[keep]
    diff = pos[i] - pos[j]
    close = np.hypot(diff[:, 0], diff[:, 1]) < limit
    i, j = i[close], j[close]
    order = np.lexsort((j, i))
    return {(int(a), int(b)) for a, b in zip(i[order], j[order])}


# --- zones and obstacles, culled by bounding boxes ----------------------------------------

class CulledPolygons:
    """
    :meth:`consensus_agent.geometry.PolygonSet.contains`, tested only near each polygon.

    A point outside a polygon's bounding box (padded by ``pad`` and a margin
    for rounding) crosses its edges an even number of times, so it is outside
    by the even-odd rule; only the (point, polygon) pairs inside a padded box
    are tested, with the same per-edge crossing expression as ``PolygonSet``.
    """

    def __init__(self, polygons, pad: float = 0.0):
        """Prepare the edges and padded bounding boxes of ``polygons``."""
        self.polygons = tuple(polygons)
        edges = [polygon_edges(p) for p in self.polygons]
        self.count = np.array([len(e) for e in edges], dtype=np.int64)
        self.start = np.concatenate([[0], np.cumsum(self.count)[:-1]]).astype(np.int64) \
            if edges else np.zeros(0, dtype=np.int64)
        stacked = np.vstack(edges) if edges else np.zeros((0, 4))
        self.x0, self.y0, self.x1, self.y1 = (stacked[:, c] for c in range(4))
        with np.errstate(divide='ignore', invalid='ignore'):
            self.slope = (self.x1 - self.x0) / (self.y1 - self.y0)
        self.degenerate = bool(np.any((self.x0 == self.x1) & (self.y0 == self.y1)))
        scale = float(np.abs(stacked).max()) if len(stacked) else 0.0
        margin = pad + 1e-6 * (1.0 + scale)
        boxes = [(v[:, 0].min(), v[:, 0].max(), v[:, 1].min(), v[:, 1].max())
                 for v in (np.asarray(p, dtype=float) for p in self.polygons)]
        self.box = np.array(boxes, dtype=float).reshape(-1, 4) + \
            np.array([-margin, margin, -margin, margin])

    def __len__(self) -> int:
        """Return the number of polygons."""
        return len(self.polygons)

    def candidates(self, pts: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return (point, polygon) pairs with the point inside the padded box."""
        b = self.box
        near = (pts[:, 0:1] >= b[None, :, 0]) & (pts[:, 0:1] <= b[None, :, 1]) & \
            (pts[:, 1:2] >= b[None, :, 2]) & (pts[:, 1:2] <= b[None, :, 3])
        return np.nonzero(near)

    def edge_pairs(self, pt: np.ndarray, poly: np.ndarray):
        """Expand (point, polygon) pairs to (pair, point, edge) over each polygon's edges."""
        count = self.count[poly]
        total = int(count.sum())
        first = np.cumsum(count) - count
        pair = np.repeat(np.arange(len(pt)), count)
        edge = np.repeat(self.start[poly], count) + (np.arange(total) - np.repeat(first, count))
        return pair, pt[pair], edge, first

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Return which of the (k, 2) ``pts`` lie inside at least one polygon."""
        out = np.zeros(len(pts), dtype=bool)
        if not len(self.polygons):
            return out
        pt, poly = self.candidates(pts)
        if not len(pt):
            return out
        pair, p, e, first = self.edge_pairs(pt, poly)
        px, py = pts[p, 0], pts[p, 1]
        straddles = (self.y0[e] > py) != (self.y1[e] > py)
        with np.errstate(invalid='ignore'):
            crossings = straddles & (px < self.x0[e] + (py - self.y0[e]) * self.slope[e])
        counts = np.add.reduceat(crossings.astype(np.int32), first)
        out[pt[counts % 2 == 1]] = True
        return out


class CulledBlocked:
    """:meth:`consensus_sim.world.World.blocked`, obstacles tested only near each robot."""

    def __init__(self, world: World):
        """Prepare the obstacles of ``world``."""
        self.world = world
        self.radius = world.radius
        self.arena = world.scenario.arena
        self.obstacles = CulledPolygons(world.scenario.obstacles, pad=world.radius)
        self.exact_fallback = self.obstacles.degenerate

    def __call__(self, pos: np.ndarray) -> np.ndarray:
        """Return which robot discs at ``pos`` (n, 2) overlap a wall or obstacle."""
        if self.exact_fallback or len(pos) <= BRUTE_FORCE_ROBOTS:
            return self.world.blocked(pos)
        arena, r = self.arena, self.radius
        out = (pos[:, 0] - r < arena.x_min) | (pos[:, 0] + r > arena.x_max) | \
            (pos[:, 1] - r < arena.y_min) | (pos[:, 1] + r > arena.y_max)
        obs = self.obstacles
        if not len(obs):
            return out
        pt, poly = obs.candidates(pos)
        if not len(pt):
            return out
        out |= obs.contains(pos)
        _, p, e, _ = obs.edge_pairs(pt, poly)
        x0, y0, x1, y1 = obs.x0[e], obs.y0[e], obs.x1[e], obs.y1[e]
        dx, dy = x1 - x0, y1 - y0
        px, py = pos[p, 0], pos[p, 1]
        s = np.clip(((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        dist = np.hypot(x0 + s * dx - px, y0 + s * dy - py)
        out[p[dist < r]] = True
        return out


# --- the laser, for a subset of robots ------------------------------------------------------

class SubsetLaser:
    """Cast :meth:`consensus_sim.world.World.scan` for chosen robots, culled for large N."""

    def __init__(self, world: World, compiled: bool = None):
        """
        Prepare the world's segments, grouped for the cull, and the beams.

        ``compiled``: cast the scans with the compiled kernel
        (:func:`consensus_sim.kernels.cast_scan`, equal to the bit, culled in
        the same way for a large fleet); default
        :func:`consensus_sim.kernels.use_compiled`.
        """
        self.world = world
        self.compiled = kernels.use_compiled() if compiled is None else bool(compiled)
        self.angles = world.angles
        self.beams = len(world.angles)
        self.fov_low = float(world.angles[0])
        self.fov_high = float(world.angles[-1])
        self.spacing = (self.fov_high - self.fov_low) / (self.beams - 1)
        self.radius = world.radius
        self.range_max = world.range_max
        self.mount = world.mount
        self.finite_range = math.isfinite(self.range_max)
        self.reach = self.range_max + 1e-6 * (1.0 + self.range_max) \
            if self.finite_range else math.inf
        # Static edges in groups: each wall on its own, each obstacle's edges together.
        scenario = world.scenario
        groups = [edge[None, :] for edge in polygon_edges(scenario.arena.wall_polygon)]
        groups += [polygon_edges(poly) for poly in scenario.obstacles]
        self.groups = [split_axis_aligned(g) for g in groups]
        self.group_box = np.array([(g[:, [0, 2]].min(), g[:, [0, 2]].max(),
                                    g[:, [1, 3]].min(), g[:, [1, 3]].max()) for g in groups])
        if self.compiled:
            kernels.warm_up()
            self._edges = kernels.grouped_scan_edges(self.groups, self.group_box)
            self._kernel_settings = {}

    def _culled(self, n: int) -> bool:
        """Return True when a fleet of ``n`` robots is scanned culled (else brute force)."""
        return self.finite_range and n > BRUTE_FORCE_ROBOTS

    def _settings(self, n: int) -> np.ndarray:
        """Return the compiled cast's settings for ``n`` robots (culled above the threshold)."""
        culled = self._culled(n)
        settings = self._kernel_settings.get(culled)
        if settings is None:
            reach = (self.reach, self.range_max + self.radius + 1.0) if culled else ()
            settings = kernels.cast_settings(self.radius, self.range_max, *reach,
                                             fov_low=self.fov_low, spacing=self.spacing)
            self._kernel_settings[culled] = settings
        return settings

    def _kernel_inputs(self, pos: np.ndarray, phi: np.ndarray, rear: bool) -> Tuple:
        """Return every robot's scanner (x, y, heading) and disc centre, for the kernel."""
        origins, heading = self._scanners(pos, phi, rear)
        scanners = np.empty((len(pos), 3))
        scanners[:, 0:2], scanners[:, 2] = origins, heading
        return scanners, np.ascontiguousarray(pos, dtype=float)

    def _static(self, origins: np.ndarray, directions: np.ndarray, n: int) -> np.ndarray:
        world = self.world
        if not self._culled(n):
            ranges = cast_axis_aligned(origins, directions, world._vertical, world._horizontal)
            if len(world._oblique):
                ranges = np.minimum(ranges, cast_segments(origins, directions, world._oblique))
            return ranges
        ranges = np.full((len(origins), self.beams), np.inf)
        b = self.group_box
        ox, oy = origins[:, 0:1], origins[:, 1:2]
        gap_x = np.maximum(np.maximum(b[None, :, 0] - ox, ox - b[None, :, 1]), 0.0)
        gap_y = np.maximum(np.maximum(b[None, :, 2] - oy, oy - b[None, :, 3]), 0.0)
        near = np.hypot(gap_x, gap_y) <= self.reach                     # (m, groups)
        for g in np.nonzero(near.any(axis=0))[0]:
            rows = np.nonzero(near[:, g])[0]
            vertical, horizontal, oblique = self.groups[g]
            o, d = origins[rows], directions[rows]
            got = cast_axis_aligned(o, d, vertical, horizontal)
            if len(oblique):
                got = np.minimum(got, cast_segments(o, d, oblique))
            ranges[rows] = np.minimum(ranges[rows], got)
        return ranges

    def _discs_dense(self, idx: np.ndarray, origins: np.ndarray, pos: np.ndarray,
                     directions: np.ndarray) -> np.ndarray:
        """Return :func:`consensus_sim.world.cast_discs` for the rows ``idx`` of all robots."""
        centres, radius = pos, self.radius
        fx = origins[:, 0:1] - centres[None, :, 0]                     # (m, n)
        fy = origins[:, 1:2] - centres[None, :, 1]
        dx, dy = directions[:, :, 0:1], directions[:, :, 1:2]           # (m, b, 1)
        fd = dx * fx[:, None, :] + dy * fy[:, None, :]                  # (m, b, n)
        c = fx * fx + fy * fy - radius * radius
        own = np.arange(len(centres))[None, :] == idx[:, None]
        c = c + np.where(own, np.inf, 0.0)
        disc = fd * fd - c[:, None, :]
        with np.errstate(invalid='ignore'):
            t = -fd - np.sqrt(disc)
        return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf).min(axis=2)

    def _windows(self, rel: np.ndarray, half: np.ndarray, full: np.ndarray):
        """Return (pair, first beam, beam count) of the beams that may touch each disc."""
        pairs, lows, counts = [], [], []
        idx = np.arange(len(rel))
        last = self.beams - 1
        for shift in (0.0, -_TWO_PI, _TWO_PI):
            centre = rel + shift
            lo = np.floor((centre - half - self.fov_low) / self.spacing).astype(np.int64) - 1
            hi = np.ceil((centre + half - self.fov_low) / self.spacing).astype(np.int64) + 1
            ok = (hi >= 0) & (lo <= last)
            if shift == 0.0:
                ok |= full
                lo = np.where(full, 0, lo)
                hi = np.where(full, last, hi)
            else:
                ok &= ~full
            lo, hi = np.maximum(lo[ok], 0), np.minimum(hi[ok], last)
            pairs.append(idx[ok])
            lows.append(lo)
            counts.append(hi - lo + 1)
        return np.concatenate(pairs), np.concatenate(lows), np.concatenate(counts)

    def _discs_culled(self, ranges: np.ndarray, idx: np.ndarray, origins: np.ndarray,
                      pos: np.ndarray, heading: np.ndarray, directions: np.ndarray) -> None:
        """Lower ``ranges`` to the discs that beams of robots ``idx`` touch (sparse pairs)."""
        q, j = grid_candidates(origins, pos, self.range_max + self.radius + 1.0)
        keep = j != idx[q]
        q, j = q[keep], j[keep]
        bx, by = pos[j, 0] - origins[q, 0], pos[j, 1] - origins[q, 1]
        dist = np.hypot(bx, by)
        near = dist <= self.range_max + self.radius + 1.0
        q, j, bx, by, dist = q[near], j[near], bx[near], by[near], dist[near]
        if not len(q):
            return
        rel = wrap_rel(np.arctan2(by, bx) - heading[q])
        full = dist <= self.radius + 1e-6
        half = np.arcsin(np.minimum(1.0, self.radius / np.where(full, 1.0, dist)))
        pair, lo, count = self._windows(rel, half, full)
        total = int(count.sum())
        if not total:
            return
        first = np.cumsum(count) - count
        beam = np.repeat(lo, count) + (np.arange(total) - np.repeat(first, count))
        pair = np.repeat(pair, count)
        row, other = q[pair], j[pair]
        # The arithmetic of consensus_sim.world.cast_discs, entry by entry.
        fx = origins[row, 0] - pos[other, 0]
        fy = origins[row, 1] - pos[other, 1]
        dx, dy = directions[row, beam, 0], directions[row, beam, 1]
        fd = dx * fx + dy * fy
        c = fx * fx + fy * fy - self.radius * self.radius
        c = c + 0.0
        disc = fd * fd - c
        with np.errstate(invalid='ignore'):
            t = -fd - np.sqrt(disc)
        hit = (disc >= 0.0) & (t >= 0.0)
        np.minimum.at(ranges.reshape(-1), row[hit] * self.beams + beam[hit], t[hit])

    def _scanners(self, pos: np.ndarray, phi: np.ndarray, rear: bool) -> Tuple:
        """Return the scanners' positions and headings of robots at ``pos``, ``phi``."""
        if rear:
            return pos, phi + np.pi
        if has_offset(self.mount):
            return laser_origins(np.column_stack([pos, phi]), self.mount)
        return pos, phi

    def scan(self, idx: np.ndarray, pos: np.ndarray, phi: np.ndarray,
             rear: bool = False) -> np.ndarray:
        """
        Return the ranges (len(idx), beams) of robots ``idx`` of all robots at ``pos``.

        Each scan is cast from the scanner's mount on its robot
        (``laser.mount``, at the centre by default); ``rear``: the rear
        scanner's, from the robot's centre, facing backward.
        """
        if self.compiled:
            scanners, centres = self._kernel_inputs(pos, phi, rear)
            cos_b, sin_b = kernels.beam_directions(scanners[idx, 2], self.angles)
            return kernels.cast_scan(scanners, np.ascontiguousarray(idx, dtype=np.int64),
                                     cos_b, sin_b, self._edges, centres,
                                     self._settings(len(pos)))
        origins, heading = self._scanners(pos[idx], phi[idx], rear)
        beams = heading[:, None] + self.angles[None, :]
        directions = np.stack([np.cos(beams), np.sin(beams)], axis=-1)
        ranges = self._static(origins, directions, len(pos))
        if len(pos) > 1:
            if not self._culled(len(pos)):
                ranges = np.minimum(ranges, self._discs_dense(idx, origins, pos, directions))
            else:
                self._discs_culled(ranges, idx, origins, pos, heading, directions)
        ranges[ranges > self.range_max] = np.inf
        return ranges

    def scanner(self, pos: np.ndarray, phi: np.ndarray,
                rear: bool = False) -> Callable[[int], np.ndarray]:
        """
        Return a function of robot k giving row k of ``scan(all, pos, phi, rear)``.

        Compiled, each call casts that one robot's beams (what every scan
        shares is prepared once), so a step that reads few scans casts few.
        In numpy one robot's scan costs a third of all of them, so the first
        call casts them all and the others read its rows; a step that reads
        none casts none.
        """
        pos = np.array(pos, dtype=float)
        phi = np.array(phi, dtype=float)
        if not self.compiled:
            cast = functools.lru_cache(maxsize=1)(
                lambda: self.scan(np.arange(len(pos)), pos, phi, rear=rear))
            return lambda k: cast()[k]
        scanners, centres = self._kernel_inputs(pos, phi, rear)
        rows = np.arange(len(pos), dtype=np.int64)
        edges, settings, angles = self._edges, self._settings(len(pos)), self.angles

        def scan_one(k: int) -> np.ndarray:
            # The beams' cosines and sines are most of a scan's cost: one robot's only.
            cos_b, sin_b = kernels.beam_directions(scanners[k:k + 1, 2], angles)
            return kernels.cast_scan(scanners, rows[k:k + 1], cos_b, sin_b,
                                     edges, centres, settings)[0]
        return scan_one


__all__ = ['BRUTE_FORCE_ROBOTS', 'CulledBlocked', 'CulledPolygons', 'grid_candidates',
           'robot_contacts_fast', 'SubsetLaser', 'wrap_rel']
