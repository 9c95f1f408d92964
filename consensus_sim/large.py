"""
Large scenarios: N robots in an arena scaled to their number.

:func:`large_scenario_dict` builds a scenario mapping (the schema of
:mod:`consensus_agent.scenario_loader`) with everything but the layout taken
from a base scenario (``paper_defaults``: the paper's motion limits,
consensus parameters, laser and avoidance), and :func:`large_scenario`
validates it with :func:`consensus_agent.scenario_loader.scenario_from_dict`.

The layout, all from one seeded generator:

* an arena whose interior is ``n * area_per_robot`` with the given aspect,
  inside walls ``wall_margin`` from the edges;
* optional no-comm zones (square boxes of ``zone_size``, not overlapping, on
  ``zone_fraction`` of the interior) and obstacles (boxes, not overlapping);
* start positions drawn uniformly, at least ``min_spacing`` apart, clear of
  the walls and obstacles (and, by default, outside the zones), with random
  headings; robots are numbered along a serpentine tour of the arena (rows
  of height ``sqrt(area_per_robot)``, alternately left to right and right to
  left), so that consecutive ids are neighbours in space;
* an adjacency that is strongly connected by construction:
  ``knn``: robot i receives its ``k`` nearest robots and its two neighbours
  on the tour (a cycle through every robot); ``ring``: the ring lattice on
  the tour, i receives i +- 1 .. i +- k/2 (mod n); ``complete``: everyone.

Link delays are one number for every link or, with ``link_delay_s='random'``,
drawn per link from [0, ``max_link_delay_s``] and rounded to milliseconds.
"""

import copy
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from consensus_agent.scenario import Scenario
from consensus_agent.scenario_loader import merged_scenario_dict, scenario_from_dict
import numpy as np

ADJACENCIES = ('knn', 'ring', 'complete')

Box = Tuple[float, float, float, float]


def arena_for(n: int, area_per_robot: float, aspect: float,
              wall_margin: float) -> Tuple[List[float], Dict[str, float]]:
    """Return the arena ``size`` and ``walls`` of an interior of ``n * area_per_robot``."""
    area = n * area_per_robot
    width = math.sqrt(area * aspect)
    height = area / width
    x_min, y_min = wall_margin, wall_margin
    x_max, y_max = round(x_min + width, 3), round(y_min + height, 3)
    size = [round(x_max + wall_margin, 3), round(y_max + wall_margin, 3)]
    return size, {'x_min': x_min, 'x_max': x_max, 'y_min': y_min, 'y_max': y_max}


def _overlaps(box: Box, others: Sequence[Box], gap: float) -> bool:
    x0, x1, y0, y1 = box
    return any(x0 < b[1] + gap and b[0] < x1 + gap and y0 < b[3] + gap and b[2] < y1 + gap
               for b in others)


def _place_boxes(rng: np.random.Generator, count: int, sizes: Sequence[Tuple[float, float]],
                 walls: Dict[str, float], gap: float, avoid: Sequence[Box] = (),
                 tries: int = 200) -> List[Box]:
    """Return up to ``count`` non-overlapping boxes inside ``walls``."""
    boxes: List[Box] = []
    for k in range(count):
        w, h = sizes[k]
        for _ in range(tries):
            x0 = round(float(rng.uniform(walls['x_min'] + gap, walls['x_max'] - gap - w)), 1)
            y0 = round(float(rng.uniform(walls['y_min'] + gap, walls['y_max'] - gap - h)), 1)
            box = (x0, round(x0 + w, 1), y0, round(y0 + h, 1))
            if not _overlaps(box, boxes, gap) and not _overlaps(box, avoid, gap):
                boxes.append(box)
                break
    return boxes


def _inside_any(points: np.ndarray, boxes: Sequence[Box], pad: float) -> np.ndarray:
    out = np.zeros(len(points), dtype=bool)
    for x0, x1, y0, y1 in boxes:
        out |= (points[:, 0] > x0 - pad) & (points[:, 0] < x1 + pad) & \
            (points[:, 1] > y0 - pad) & (points[:, 1] < y1 + pad)
    return out


def start_positions(rng: np.random.Generator, n: int, walls: Dict[str, float],
                    min_spacing: float, clearance: float, keep_out: Sequence[Box],
                    tries_per_robot: int = 400) -> np.ndarray:
    """
    Return (n, 2) positions drawn uniformly, ``min_spacing`` apart.

    Every position is ``clearance`` inside the walls and outside the boxes
    ``keep_out`` padded by ``clearance``.  Candidates are drawn in batches and
    accepted one by one (dart throwing); raises ValueError when the arena is
    too full to place ``n`` robots.
    """
    lo = np.array([walls['x_min'] + clearance, walls['y_min'] + clearance])
    hi = np.array([walls['x_max'] - clearance, walls['y_max'] - clearance])
    placed = np.empty((n, 2))
    count = 0
    budget = tries_per_robot * n
    spacing2 = min_spacing * min_spacing
    while count < n and budget > 0:
        batch = rng.uniform(lo, hi, size=(max(64, 2 * (n - count)), 2))
        batch = batch[~_inside_any(batch, keep_out, clearance)]
        budget -= len(batch) + 1
        for p in batch:
            if count:
                d = placed[:count] - p
                if np.min(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < spacing2:
                    continue
            placed[count] = p
            count += 1
            if count == n:
                break
    if count < n:
        raise ValueError(f'could place only {count} of {n} robots {min_spacing} apart; '
                         f'give them more room (area_per_robot)')
    return placed


def serpentine_order(points: np.ndarray, row_height: float, y_min: float) -> np.ndarray:
    """Return the indices of ``points`` along a boustrophedon tour of rows."""
    row = np.floor((points[:, 1] - y_min) / row_height).astype(np.int64)
    x = np.where(row % 2 == 0, points[:, 0], -points[:, 0])
    return np.lexsort((x, row))


def adjacency_matrix(points: np.ndarray, kind: str, k: int) -> np.ndarray:
    """
    Return the 0/1 adjacency (i receives j) of robots at ``points``.

    ``points`` are in tour order (see the module docstring); every kind is
    strongly connected by construction.
    """
    n = len(points)
    a = np.zeros((n, n), dtype=np.int64)
    idx = np.arange(n)
    if kind == 'complete':
        a[:] = 1
    elif kind == 'ring':
        for step in range(1, max(1, k // 2) + 1):
            a[idx, (idx + step) % n] = 1
            a[idx, (idx - step) % n] = 1
    elif kind == 'knn':
        d = points[:, None, :] - points[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])
        dist[idx, idx] = np.inf
        nearest = np.argsort(dist, axis=1, kind='stable')[:, :min(k, n - 1)]
        a[idx[:, None], nearest] = 1
        a[idx, (idx + 1) % n] = 1
        a[idx, (idx - 1) % n] = 1
    else:
        raise ValueError(f'unknown adjacency {kind!r}; expected one of {", ".join(ADJACENCIES)}')
    a[idx, idx] = 0
    return a


def large_scenario_dict(n: int, seed: int = 0, *, area_per_robot: float = 40000.0,
                        aspect: float = 16.0 / 9.0, wall_margin: float = 30.0,
                        min_spacing: float = 30.0, adjacency: str = 'knn', k: int = 4,
                        zone_fraction: float = 0.0, zone_size: float = 110.0,
                        zones_keep_clear: bool = True, obstacles: int = 0,
                        obstacle_size: Tuple[float, float] = (40.0, 70.0),
                        link_delay_s: Union[float, str] = 0.6,
                        max_link_delay_s: float = 0.6, step_max: Optional[int] = None,
                        behaviour: Optional[str] = None, turn_side: Optional[str] = None,
                        base: str = 'paper_defaults',
                        name: Optional[str] = None) -> Dict[str, Any]:
    """Return the mapping of a scenario of ``n`` robots (see the module docstring)."""
    if n < 2:
        raise ValueError(f'a scenario needs at least 2 robots, got {n}')
    rng = np.random.default_rng(seed)
    data = copy.deepcopy(merged_scenario_dict(base))
    radius = float(data['robots']['radius'])
    size, walls = arena_for(n, area_per_robot, aspect, wall_margin)
    interior = (walls['x_max'] - walls['x_min']) * (walls['y_max'] - walls['y_min'])

    zone_count = int(math.ceil(zone_fraction * interior / (zone_size * zone_size)))
    zones = _place_boxes(rng, zone_count, [(zone_size, zone_size)] * zone_count, walls,
                         gap=10.0)
    sizes = [tuple(float(s) for s in np.round(rng.uniform(*obstacle_size, size=2), 1))
             for _ in range(obstacles)]
    obstacle_boxes = _place_boxes(rng, obstacles, sizes, walls, gap=4.0 * radius)

    keep_out = obstacle_boxes + (zones if zones_keep_clear else [])
    clearance = radius + 2.0
    points = start_positions(rng, n, walls, max(min_spacing, 2.0 * radius + 1e-6), clearance,
                             keep_out)
    headings = rng.uniform(-180.0, 180.0, size=n)
    order = serpentine_order(points, math.sqrt(area_per_robot), walls['y_min'])
    points, headings = np.round(points[order], 3), np.round(headings[order], 3)
    matrix = adjacency_matrix(points, adjacency, k)

    if link_delay_s == 'random':
        delays = np.round(rng.uniform(0.0, max_link_delay_s, size=(n, n)), 3)
        np.fill_diagonal(delays, 0.0)
        link_delay: Any = delays.tolist()
    else:
        link_delay = float(link_delay_s)

    data['name'] = name or f'large_{adjacency}_{n}_seed{seed}'
    data['description'] = (
        f'{n} robots, seed {seed}, {adjacency} adjacency (k = {k}), '
        f'{len(zones)} zones, {len(obstacle_boxes)} obstacles; generated by '
        f'consensus_sim.large.')
    data['arena'] = {'size': size, 'walls': walls}
    data['robots'] = {'radius': radius, 'heading_deg': 0.0,
                      'start': [[float(x), float(y), float(h)]
                                for (x, y), h in zip(points.tolist(), headings.tolist())]}
    comm = data.setdefault('communication', {})
    comm['adjacency'] = matrix.tolist()
    comm['link_delay_s'] = link_delay
    comm['zones'] = [{'box': list(b)} for b in zones]
    data['obstacles'] = [{'box': list(b)} for b in obstacle_boxes]
    if step_max is not None:
        data['consensus']['step_max'] = int(step_max)
    if turn_side is not None:
        data['consensus']['turn_side'] = turn_side
    if behaviour is not None:
        data.setdefault('run', {})['behaviour'] = behaviour
    data.pop('paper', None)
    return data


def large_scenario(n: int, seed: int = 0, **options) -> Scenario:
    """Return a validated scenario of ``n`` robots (options of :func:`large_scenario_dict`)."""
    data = large_scenario_dict(n, seed, **options)
    return scenario_from_dict(data, source=f'<{data["name"]}>')


__all__ = ['ADJACENCIES', 'adjacency_matrix', 'arena_for', 'large_scenario',
           'large_scenario_dict', 'serpentine_order', 'start_positions']
