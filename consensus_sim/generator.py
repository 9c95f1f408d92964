"""
Randomised arenas: seeded scenarios in the paper's arena, for Monte Carlo studies.

:func:`generate` returns a plain scenario mapping, complete in itself (no
``extends``), that :func:`consensus_agent.scenario_loader.scenario_from_dict`
validates; :func:`write_scenario` writes it as a normal YAML scenario file that
``consensus-batch run FILE`` runs alone.  Everything but what is drawn comes
from the base scenario (``config/paper_defaults.yaml``: the 1412 x 773 px
arena, six agents, A1, the section-6 motion and consensus parameters).

What is drawn, in this order, each from its own random stream:

1. ``obstacles`` boxes with sides in ``obstacle_side`` (px), inside the walls
   with ``obstacle_margin`` to the walls and between obstacles;
2. the robots' start poses: uniform in the interior, a disc of radius
   ``robot radius + clearance`` clear of the walls and of every obstacle, at
   least ``min_spacing`` apart, heading uniform in whole degrees;
3. the no-comm zones: axis-aligned boxes, disjoint, clear of the obstacles and
   of every start disc (radius + ``clearance``), whose total area is the given
   fraction of the interior: the area is split at random over ``zones`` boxes
   (by default one per 1.25 % of the interior, rounded up: 3 % -> 3, 5 % -> 4,
   10 % -> 8, 20 % -> 16), each with an aspect ratio within 1:2 .. 2:1 and
   sides in ``zone_side``.  Corners are whole pixels; the last box's height
   absorbs the rounding, and the fraction measured with
   :func:`~consensus_agent.scenario_loader.zone_fraction` is checked to be
   within ``zone_tolerance`` (default 0.0005, i.e. +-0.05 percentage points);
4. with ``adjacency='random'``, a directed graph in which each link is present
   with probability ``link_probability``, redrawn until it is strongly
   connected; with ``'a1'`` (the default, six robots only) the paper's A1.

Streams: steps 1, 2 and 4 depend on the seed only and step 3 on the seed and
the fraction, so the arenas of one seed at 3 %, 5 % and 10 % have the same
robots and obstacles and differ only in their zones.  The same seed and
options give the same mapping on every machine (numpy's PCG64 through
:class:`numpy.random.SeedSequence`).
"""

import copy
from dataclasses import asdict, dataclass, fields, replace
import functools
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from consensus_agent.geometry import box_polygon, disc_overlaps_polygon
from consensus_agent.scenario import Scenario
from consensus_agent.scenario_loader import (load_scenario, merged_scenario_dict,
                                             resolve_scenario_path, scenario_from_dict,
                                             zone_fraction)
import numpy as np
import yaml

PathLike = Union[str, Path]
Box = Tuple[int, int, int, int]

ADJACENCIES = ('a1', 'random')
#: Interior fraction per zone box when the number of boxes is not given.
FRACTION_PER_ZONE = 0.0125
_STREAM_OBSTACLES, _STREAM_STARTS, _STREAM_ZONES, _STREAM_ADJACENCY = range(4)


class GeneratorError(ValueError):
    """Options that cannot give a scenario (or none was found in the attempts allowed)."""


@dataclass(frozen=True)
class GeneratorOptions:
    """What a generated arena looks like (lengths in the base scenario's unit, px)."""

    robots: int = 6
    obstacles: int = 2
    obstacle_side: Tuple[float, float] = (20.0, 60.0)
    obstacle_margin: float = 30.0
    zones: Optional[int] = None             # boxes; None: ceil(fraction / 1.25 %)
    zone_side: Tuple[float, float] = (40.0, 300.0)
    zone_tolerance: float = 0.0005          # |measured - asked| fraction
    min_spacing: float = 60.0               # between start positions
    clearance: float = 10.0                 # start disc to walls, obstacles, zones
    adjacency: str = 'a1'                   # a1 or random
    link_probability: float = 0.5
    step_max: int = 2500
    base: str = 'paper_defaults'
    attempts: int = 200                     # redraws of a layer before giving up

    def check(self) -> None:
        """Raise :class:`GeneratorError` unless the options are usable."""
        if self.robots < 2:
            raise GeneratorError(f'robots: expected at least 2, got {self.robots}')
        if self.adjacency not in ADJACENCIES:
            raise GeneratorError(f'adjacency: expected one of {", ".join(ADJACENCIES)}, '
                                 f'got {self.adjacency!r}')
        if self.adjacency == 'a1' and self.robots != 6:
            raise GeneratorError(f'adjacency a1 is for 6 robots, got {self.robots}; use '
                                 'adjacency random')
        if self.obstacles < 0:
            raise GeneratorError(f'obstacles: expected >= 0, got {self.obstacles}')
        for name in ('obstacle_side', 'zone_side'):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise GeneratorError(f'{name}: expected 0 < min <= max, got {lo}, {hi}')
        if self.zones is not None and self.zones < 1:
            raise GeneratorError(f'zones: expected >= 1 box, got {self.zones}')
        if not 0.0 < self.link_probability <= 1.0:
            raise GeneratorError('link_probability: expected 0 < p <= 1, got '
                                 f'{self.link_probability}')
        if self.step_max < 1 or self.attempts < 1:
            raise GeneratorError('step_max and attempts must be >= 1')
        if self.zone_tolerance <= 0.0 or self.min_spacing < 0.0 or self.clearance < 0.0:
            raise GeneratorError('zone_tolerance must be > 0, min_spacing and clearance >= 0')


def scenario_name(seed: int, fraction: float) -> str:
    """Return the name of the arena of ``seed`` at zone ``fraction``: arena_s<seed>_z<bp>."""
    return f'arena_s{int(seed)}_z{round(fraction * 10000):04d}'


def zone_count(fraction: float, options: GeneratorOptions = GeneratorOptions()) -> int:
    """Return the number of zone boxes for ``fraction`` (0 for no zones)."""
    if fraction <= 0.0:
        return 0
    if options.zones is not None:
        return options.zones
    return max(1, math.ceil(fraction / FRACTION_PER_ZONE - 1e-9))


def _rng(seed: int, stream: int, *more: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), stream, *more]))


def _boxes_overlap(a: Box, b: Box, gap: float = 0.0) -> bool:
    return (a[0] < b[1] + gap and b[0] < a[1] + gap
            and a[2] < b[3] + gap and b[2] < a[3] + gap)


def _draw_obstacles(rng, scenario: Scenario, o: GeneratorOptions) -> List[Box]:
    a = scenario.arena
    lo, hi = o.obstacle_side
    m = o.obstacle_margin
    boxes: List[Box] = []
    for _ in range(o.obstacles):
        for _ in range(o.attempts):
            w = int(round(rng.uniform(lo, hi)))
            h = int(round(rng.uniform(lo, hi)))
            x_lo, x_hi = a.x_min + m, a.x_max - m - w
            y_lo, y_hi = a.y_min + m, a.y_max - m - h
            if x_hi < x_lo or y_hi < y_lo:
                raise GeneratorError('obstacle_side and obstacle_margin leave no room in '
                                     'the arena')
            x0 = int(math.ceil(rng.uniform(x_lo, x_hi)))
            y0 = int(math.ceil(rng.uniform(y_lo, y_hi)))
            box = (x0, min(x0 + w, int(a.x_max - m)), y0, min(y0 + h, int(a.y_max - m)))
            if box[1] > box[0] and box[3] > box[2] and \
                    not any(_boxes_overlap(box, b, m) for b in boxes):
                boxes.append(box)
                break
        else:
            raise GeneratorError(f'could not place {o.obstacles} obstacles in '
                                 f'{o.attempts} attempts each')
    return boxes


def _draw_starts(rng, scenario: Scenario, obstacles: Sequence[Box],
                 o: GeneratorOptions) -> List[Tuple[float, float, int]]:
    a = scenario.arena
    keep = scenario.robot_radius + o.clearance
    polys = [box_polygon(*b) for b in obstacles]
    starts: List[Tuple[float, float, int]] = []
    tries = 0
    while len(starts) < o.robots:
        tries += 1
        if tries > o.attempts * o.robots * 10:
            raise GeneratorError(f'could not place {o.robots} robots {o.min_spacing} apart '
                                 'clear of the obstacles')
        x = round(float(rng.uniform(a.x_min + keep, a.x_max - keep)), 1)
        y = round(float(rng.uniform(a.y_min + keep, a.y_max - keep)), 1)
        heading = int(rng.integers(0, 360))
        if any(disc_overlaps_polygon(x, y, keep, p) for p in polys):
            continue
        if any(math.hypot(x - sx, y - sy) < o.min_spacing for sx, sy, _ in starts):
            continue
        starts.append((x, y, heading))
    return starts


def _zone_clear(box: Box, zones: Sequence[Box], obstacles: Sequence[Box],
                starts: Sequence[Tuple[float, float, int]], keep: float) -> bool:
    if any(_boxes_overlap(box, z) for z in zones):
        return False
    if any(_boxes_overlap(box, b) for b in obstacles):
        return False
    poly = box_polygon(*box)
    return not any(disc_overlaps_polygon(x, y, keep, poly) for x, y, _ in starts)


def _zone_sizes(rng, total: float, k: int, o: GeneratorOptions) -> Optional[List[Tuple[int, int]]]:
    """Return k (width, height) in whole px with the areas summing to about ``total``."""
    lo, hi = o.zone_side
    weights = rng.dirichlet(np.full(k, 4.0))
    sizes = []
    left = total
    for i in range(k):
        area = left if i == k - 1 else total * float(weights[i])
        aspect = math.exp(rng.uniform(-math.log(2.0), math.log(2.0)))
        w = int(round(math.sqrt(area * aspect)))
        if i == k - 1:
            w = max(w, 1)
            h = int(round(area / w))
        else:
            h = int(round(area / max(w, 1)))
        if not (lo <= w <= hi and lo <= h <= hi):
            return None
        sizes.append((w, h))
        left -= w * h
        if left <= 0.0 and i < k - 1:
            return None
    return sizes


def _draw_zones(rng, scenario: Scenario, fraction: float, obstacles: Sequence[Box],
                starts: Sequence[Tuple[float, float, int]], o: GeneratorOptions) -> List[Box]:
    k = zone_count(fraction, o)
    if k == 0:
        return []
    a = scenario.arena
    total = fraction * a.interior_area
    keep = scenario.robot_radius + o.clearance
    for _ in range(o.attempts):
        sizes = _zone_sizes(rng, total, k, o)
        if sizes is None:
            continue
        zones: List[Box] = []
        for w, h in sorted(sizes, key=lambda s: -s[0] * s[1]):
            x_lo, x_hi = int(math.ceil(a.x_min)), int(math.floor(a.x_max)) - w
            y_lo, y_hi = int(math.ceil(a.y_min)), int(math.floor(a.y_max)) - h
            if x_hi < x_lo or y_hi < y_lo:
                break
            for _ in range(o.attempts):
                x0 = int(rng.integers(x_lo, x_hi + 1))
                y0 = int(rng.integers(y_lo, y_hi + 1))
                box = (x0, x0 + w, y0, y0 + h)
                if _zone_clear(box, zones, obstacles, starts, keep):
                    zones.append(box)
                    break
            else:
                break
        if len(zones) == k:
            return zones
    raise GeneratorError(f'could not place {k} zones covering {100.0 * fraction:g}% of the '
                         f'interior in {o.attempts} attempts')


def _strongly_connected(matrix: np.ndarray) -> bool:
    n = len(matrix)
    for links in (matrix, matrix.T):
        seen = {0}
        todo = [0]
        while todo:
            k = todo.pop()
            for other in np.nonzero(links[:, k])[0]:
                if int(other) not in seen:
                    seen.add(int(other))
                    todo.append(int(other))
        if len(seen) < n:
            return False
    return True


def random_adjacency(rng, n: int, p: float, attempts: int = 1000) -> List[List[int]]:
    """
    Return a random strongly connected n x n adjacency of 0/1 (``A[i][j] = 1``: i hears j).

    Each off-diagonal link is present with probability ``p``; the draw is repeated
    until the graph is strongly connected.
    """
    for _ in range(attempts):
        matrix = (rng.random((n, n)) < p).astype(int)
        np.fill_diagonal(matrix, 0)
        if matrix.any(axis=1).all() and _strongly_connected(matrix):
            return matrix.tolist()
    raise GeneratorError(f'no strongly connected graph of {n} robots with link probability '
                         f'{p} in {attempts} draws')


def _base(name: PathLike) -> Tuple[Scenario, Dict[str, Any]]:
    """
    Return the base scenario ``name`` and its merged mapping (do not modify it).

    Read once per process and file version (path and modification time): a
    study generates hundreds of arenas on the same base, and parsing it took
    about a quarter of each arena's time.
    """
    path = resolve_scenario_path(name)
    return _read_base(str(path), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _read_base(path: str, mtime_ns: int) -> Tuple[Scenario, Dict[str, Any]]:
    return load_scenario(path), merged_scenario_dict(path)


def generate(seed: int, fraction: float, options: Optional[GeneratorOptions] = None,
             **changes: Any) -> Dict[str, Any]:
    """
    Return the scenario mapping of the arena of ``seed`` with zones on ``fraction``.

    ``options`` (or keyword ``changes`` to the defaults) shape the arena; see
    :class:`GeneratorOptions`.  The mapping is validated before it is returned.
    """
    o = replace(options or GeneratorOptions(), **changes)
    o.check()
    seed = int(seed)
    if not 0 <= seed < 2 ** 32:
        raise GeneratorError(f'seed: expected 0 <= seed < 2**32, got {seed}')
    if not 0.0 <= fraction <= 0.5:
        raise GeneratorError(f'fraction: expected 0 <= fraction <= 0.5, got {fraction}')
    base, merged = _base(o.base)
    data = copy.deepcopy(merged)
    obstacles = _draw_obstacles(_rng(seed, _STREAM_OBSTACLES), base, o)
    starts = _draw_starts(_rng(seed, _STREAM_STARTS), base, obstacles, o)
    zones = _draw_zones(_rng(seed, _STREAM_ZONES, round(fraction * 1e6)), base, fraction,
                        obstacles, starts, o)
    if o.adjacency == 'random':
        adjacency = random_adjacency(_rng(seed, _STREAM_ADJACENCY), o.robots,
                                     o.link_probability)
    else:
        adjacency = [list(row) for row in base.adjacency]
    name = scenario_name(seed, fraction)
    data['name'] = name
    data['robots']['start'] = [[x, y, h] for x, y, h in starts]
    data['communication']['adjacency'] = adjacency
    data['communication']['zones'] = [{'box': list(b)} for b in zones]
    data['obstacles'] = [{'box': list(b)} for b in obstacles]
    data['consensus']['step_max'] = int(o.step_max)
    data.setdefault('run', {})['seed'] = seed
    data.pop('paper', None)
    scenario = scenario_from_dict(data, name)
    measured = zone_fraction(scenario)
    if abs(measured - fraction) > o.zone_tolerance:
        raise GeneratorError(f'{name}: zones cover {100.0 * measured:.3f}% of the interior, '
                             f'asked {100.0 * fraction:g}% +- {100.0 * o.zone_tolerance:g}')
    data['description'] = (
        f'Random arena (consensus_sim.generator): seed {seed}, {o.robots} robots, '
        f'{len(zones)} no-comm zones on {100.0 * measured:.2f}% of the interior (asked '
        f'{100.0 * fraction:g}%), {len(obstacles)} obstacles, adjacency '
        f'{"A1" if o.adjacency == "a1" else "random, p = %g" % o.link_probability}; '
        f'everything else from {o.base}.')
    return data


def generated_scenario(seed: int, fraction: float, options: Optional[GeneratorOptions] = None,
                       **changes: Any) -> Scenario:
    """Return the validated :class:`Scenario` of :func:`generate`."""
    data = generate(seed, fraction, options, **changes)
    return scenario_from_dict(data, data['name'])


def to_yaml(data: Dict[str, Any]) -> str:
    """Return a scenario mapping as YAML text, with a header comment."""
    head = ('# A random arena of consensus_sim.generator (consensus-batch generate).\n'
            '# Units as in paper_defaults.yaml: px (1 px = 1 mm), kinematics per step,\n'
            "# 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's "
            'broadcast.\n')
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99)
    return head + body


def write_scenario(data: Dict[str, Any], path: PathLike) -> Path:
    """Write a scenario mapping as a YAML file and return its path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(to_yaml(data), encoding='utf-8')
    return out


def options_dict(options: GeneratorOptions) -> Dict[str, Any]:
    """Return the options as a JSON-friendly mapping."""
    out = asdict(options)
    for f in fields(options):
        if isinstance(out[f.name], tuple):
            out[f.name] = list(out[f.name])
    return out


__all__ = ['ADJACENCIES', 'generate', 'generated_scenario', 'GeneratorError',
           'GeneratorOptions', 'options_dict', 'random_adjacency', 'scenario_name',
           'to_yaml', 'write_scenario', 'zone_count']
