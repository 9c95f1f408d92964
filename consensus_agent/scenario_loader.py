"""
Load scenario files (YAML), validate them and build :class:`Scenario` objects.

A scenario file describes the arena, the robots and every parameter of a run.
Lengths are in ``units.length`` (the paper's pixels; one pixel is
``units.metres_per_unit`` metres on a real robot).  Kinematic values are given
per ``units.time``, which is ``step`` (the control period, ``units.step_s``
seconds) or ``s``; the loader converts them to per-second values, so a
:class:`Scenario` always holds length/s, length/s^2 and rad/s.  Angles are given
in degrees and stored in radians.  Delays (``*_s``) and the paper's times are in
seconds whatever ``units.time`` says.  Step counts stay integers.

Schema (``*`` marks a required key)::

    name*: case_b_3pct               # [a-z0-9_]+
    description: text
    extends: paper_defaults.yaml     # base file, path relative to this file
    units*: {length: px, metres_per_unit: 0.001, time*: step|s, step_s*: 0.2}
    arena*: {size*: [w, h], walls: {x_min, x_max, y_min, y_max},
             contacts: solid|pass_through}   # bodies block each other (default), or robots overlap
    robots*: {radius*: 5, heading_deg: 0, start*: [[x, y], [x, y, heading_deg], ...],
              laser: true,           # or one per robot: which robots have a laser
              base: ideal}           # or one per robot: ideal|patrolbot|beaglebone (sim node)
    communication*:
      adjacency*: n x n of 0/1       # A[i][j] = 1: agent i receives agent j's broadcast
      processing_delay_s: 0.1        # tau_i
      link_delay_s: 0.6              # one number for all links, or n x n (diagonal ignored)
      zones: [{box: [x0, x1, y0, y1]}, {polygon: [[x, y], ...]}]   # no-comm zones
    obstacles: [{box: ...}, {polygon: ...}]
    motion*: {v_max*, v_min (-v_max), accel*, decel*, turn_rate_max_deg (30 per step)}
    consensus*: {ccr*, step_min*, step_max*, b1*, b2*, phi_b_deg*,
                 peer_gain (0.5 per s), backtrack_max_steps (4 * b1),
                 turn_side (left|right|laser), peer_timeout_s (1.5 step_s),
                 history_timeout_s (10), finish_brake (false), slow_turns (false),
                 backtrack_growth (1)}
    laser: {beams, fov_deg, range_max, range_min,
            mount: [x, y, yaw_deg],    # scanner in the body frame (default at the centre)
            rear: false}               # a second scanner looking backward (rear guard)
    avoidance: {halt_distance, front_distance, front_half_angle_deg, sector_deg,
                corridor_half_width, corridor_angles_deg: [lo, hi], side_distance,
                side_angles_deg: [lo, hi], min_turn_deg, max_turn_deg,
                reference: centre|edge,   # distances from the robot's centre or body edge
                neighbours: false,        # also avoid where the neighbours heard will be
                clearance: 0,             # more room for rule 1 at full speed (ours)
                margin: 0,                # more room for rule 1 at every speed, radii (ours)
                other_way: false,         # goal behind, near turn blocked: turn the far way (ours)
                turn_guard: false,        # no turn toward what rule 1 guards (ours)
                commit_turn: false,       # rule 1 keeps turning the way it began (ours)
                goal_bound: false}        # rules 2-4 look no farther than the goal (ours)
    run: {behaviour: memoryless|peer|backtracking|history|history_backtrack, seed: 0}
    paper: {case: B, zones: 0.03, time_s: {behaviour: seconds or null}, backtracks_last: 5}

``consensus.history_timeout_s`` (seconds, > 0, default 10) matters only to the
``history_backtrack`` behaviour: an agent that has followed its remembered
consensus point without hearing anyone for this long more than the straight
drive there at ``v_max`` takes gives up on it and back-tracks (see
:mod:`consensus_agent.behaviours`).

``consensus.finish_brake`` (ours, default false: the paper's rule): a robot
that has begun to brake inside the consensus circle brakes to rest before it
may seek again, even if the consensus point has moved out of reach meanwhile
(the paper re-checks ``r <= ccr`` at every step and seeks again at once).  A
robot whose braking distance ``v_max^2 / (2 decel)`` is comparable to ``ccr``
otherwise coasts out of the circle when it enters it off-centre, seeks again
at full speed and can circle the gathered group for good (the hardware
scenarios: 400 mm of braking against a ccr of 450 mm).  From rest, it turns
toward the point at low speed and comes back in.

``consensus.slow_turns`` (ours, default false: the paper's robots seek at
``v_max`` whatever their heading): the speed a robot seeks with (``SEEK`` and
``HISTORY``) is ``v_max * cos(e)`` for a heading error ``e`` to the point, and
zero beyond 90 deg, so that it turns toward the point before it speeds up.
At full speed the turn-rate limit draws a circle of ``v_max / omega_max``
(76 mm for the hardware robots), and a robot whose point lies behind a halted
neighbour otherwise loops beside it, pushed off by the laser rules and pulled
back by the seek, for tens of seconds.  It suits the hardware scenarios, not
the paper's arenas, where robots slowing to turn among the others multiply
the contacts (docs/scenarios.md).

With ``extends`` the base file is loaded first (recursively; cycles are an
error) and the file is merged onto it: mappings merge key by key, every other
value (numbers, strings, lists) replaces the base's.  The merged result is then
validated as a whole.  A file that extends another must give its own ``name``.
Every key is checked (a typo is an error naming the allowed keys), and nothing
is returned unless everything is valid: any problem raises
:class:`ScenarioError`, whose message names the file, the dotted path of the
field and what was expected against what was found.
"""

from dataclasses import replace
import math
import os
from pathlib import Path
import re
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from consensus_agent.behaviours import BEHAVIOURS
from consensus_agent.geometry import (box_polygon, disc_overlaps_polygon, polygon_area,
                                      self_intersection, union_area, wrap_angle)
from consensus_agent.scenario import (Arena, AvoidanceParams, BASE_MODELS, ConsensusParams,
                                      LaserParams, MotionLimits, PaperReference, Point, Polygon,
                                      Robot, Scenario, Units)
import yaml

PathLike = Union[str, 'os.PathLike[str]']

TURN_SIDES = ('left', 'right', 'laser')
#: Contact rules of ``arena.contacts`` (see :mod:`consensus_sim.contacts`).
CONTACT_RULES = ('solid', 'pass_through')
#: What ``avoidance`` distances are measured from.
AVOIDANCE_REFERENCES = ('centre', 'edge')
TIME_UNITS = ('step', 's')
PACKAGE = 'consensus_agent'

TOP_KEYS = ('name', 'description', 'extends', 'units', 'arena', 'robots', 'communication',
            'obstacles', 'motion', 'consensus', 'laser', 'avoidance', 'run', 'paper')

_NAME_RE = re.compile(r'[a-z0-9_]+')
_LENGTH_UNIT_RE = re.compile(r'[A-Za-z_]+')
_PLAIN_KEY_RE = re.compile(r'[A-Za-z0-9_-]{1,40}')
_MAX_EXTENDS_DEPTH = 32
_MAX_VERTICES = 1000
_MAX_ROBOTS = 1000
_MAX_STEPS = 10 ** 7
_MAX_BEAMS = 100000
_DEFAULT_TURN_RATE_DEG_PER_STEP = 30.0
_DEFAULT_PEER_GAIN_PER_S = 0.5
_DEFAULT_HISTORY_TIMEOUT_S = ConsensusParams.history_timeout_s
_EPS = 1e-9


class ScenarioError(ValueError):
    """
    A scenario file or mapping that does not describe a valid scenario.

    The message reads ``<file>: <field.path>: expected <what>, got <what>``;
    the parts are kept in the attributes ``source``, ``field``, ``expected``
    and ``got``.
    """

    def __init__(self, source: str, field: str, expected: str, got: str, note: str = ''):
        self.source = source
        self.field = field
        self.expected = expected
        self.got = got
        self.note = note
        head = f'{source}: {field}' if field else source
        message = f'{head}: expected {expected}, got {got}'
        if note:
            message += f' ({note})'
        super().__init__(message)

    def __reduce__(self):
        """Pickle with the constructor's arguments."""
        return (type(self), (self.source, self.field, self.expected, self.got, self.note))


# --------------------------------------------------------------------------- YAML input


class _UniqueKeyLoader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):
    """A safe YAML loader that rejects duplicate keys in a mapping."""


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    mapping = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                'found an unhashable key', key_node.start_mark) from None
        if key in mapping:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                f'found the duplicate key {key!r}', key_node.start_mark)
        mapping[key] = loader.construct_object(value_node, deep=True)
    return mapping


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


def _read_yaml(path: Path, display: str, blame: Optional[Tuple[str, str]] = None) -> Any:
    """Parse one YAML file; errors name ``display`` or, if given, the ``blame`` field."""
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, ValueError) as exc:
        reason = getattr(exc, 'strerror', None) or str(exc)
        if blame:
            raise ScenarioError(blame[0], blame[1], 'an existing, readable scenario file',
                                f'{display!r} ({reason})') from None
        raise ScenarioError(display, '', 'an existing, readable scenario file',
                            reason) from None
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        detail = ' '.join(str(exc).split())
        raise ScenarioError(display, '', 'valid YAML', _clip(detail, 200)) from None
    except (RecursionError, ValueError, TypeError) as exc:
        raise ScenarioError(display, '', 'valid YAML', type(exc).__name__) from None


# --------------------------------------------------------------------------- messages


def _clip(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _desc(value: Any) -> str:
    """Describe a value for an error message, briefly and safely."""
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return f'bool {str(value).lower()}'
    if isinstance(value, int):
        if value.bit_length() > 64:
            return f'an int of {value.bit_length()} bits'
        return f'int {value}'
    if isinstance(value, float):
        return f'float {value!r}'
    if isinstance(value, str):
        return f'string {_clip(repr(value))}'
    if isinstance(value, (list, tuple)):
        return f'a list of {len(value)} items'
    if isinstance(value, dict):
        keys = [_key_text(k) for k in list(value)[:6]]
        more = ', ...' if len(value) > 6 else ''
        return f'a mapping with keys [{", ".join(keys)}{more}]'
    return f'a {type(value).__name__}'


def _key_text(key: Any) -> str:
    if isinstance(key, str):
        return key if _PLAIN_KEY_RE.fullmatch(key) else _clip(repr(key), 40)
    return _desc(key)


def _join(path: str, key: Union[str, int]) -> str:
    if isinstance(key, int):
        return f'{path}[{key}]'
    return f'{path}.{key}' if path else key


def _fmt(x: float) -> str:
    return f'{x:g}'


class _Ctx:
    """Where the data came from, for error messages."""

    def __init__(self, source: str, provenance: Dict[str, str]):
        self.source = source
        self.provenance = provenance

    def origin(self, path: str) -> str:
        probe = path
        while probe:
            if probe in self.provenance:
                return self.provenance[probe]
            cut = max(probe.rfind('.'), probe.rfind('['))
            probe = probe[:cut] if cut > 0 else ''
        return self.source

    def fail(self, path: str, expected: str, got: str) -> None:
        origin = self.origin(path)
        note = f'inherited by {self.source}' if origin != self.source else ''
        raise ScenarioError(origin, path, expected, got, note)


# --------------------------------------------------------------------------- extends


def _merge(base: Dict, over: Dict, provenance: Dict[str, str], source: str,
           prefix: str) -> Dict:
    """Deep-merge ``over`` onto ``base``: mappings merge, anything else replaces."""
    out = dict(base)
    for key, value in over.items():
        path = _join(prefix, _key_text(key))
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, provenance, source, path)
            continue
        out[key] = value
        for old in [p for p in provenance
                    if p == path or p.startswith(path + '.') or p.startswith(path + '[')]:
            del provenance[old]
        provenance[path] = source
    return out


def _resolve_extends(data: Any, source: str, base_dir: Path,
                     chain: Tuple[Tuple[Path, str], ...]) -> Tuple[Dict, Dict[str, str]]:
    """Return ``data`` merged onto its bases, and which file gave each value."""
    if not isinstance(data, dict):
        raise ScenarioError(source, '', 'a mapping of scenario sections', _desc(data))
    data = dict(data)
    if 'extends' not in data:
        return data, {_key_text(k): source for k in data}
    base_name = data.pop('extends')
    if 'name' not in data:
        raise ScenarioError(source, 'name', "the file's own name (a name is not inherited "
                            'through extends)', 'nothing')
    if not isinstance(base_name, str) or not base_name.strip():
        raise ScenarioError(source, 'extends', 'the path of a base scenario file',
                            _desc(base_name))
    if len(chain) >= _MAX_EXTENDS_DEPTH:
        raise ScenarioError(source, 'extends',
                            f'at most {_MAX_EXTENDS_DEPTH} levels of extends',
                            'a deeper chain')
    try:
        base_path = (base_dir / base_name).resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise ScenarioError(source, 'extends', 'the path of a base scenario file',
                            f'{_desc(base_name)} ({type(exc).__name__})') from None
    base_display = os.path.normpath(os.path.join(os.path.dirname(source), base_name))
    for seen, seen_display in chain:
        if seen == base_path:
            names = [d for _, d in chain] + [base_display]
            raise ScenarioError(source, 'extends', 'a chain of extends without cycles',
                                'the cycle ' + ' -> '.join(names))
    base_data = _read_yaml(base_path, base_display, (source, 'extends'))
    base, provenance = _resolve_extends(base_data, base_display, base_path.parent,
                                        chain + ((base_path, base_display),))
    merged = _merge(base, data, provenance, source, '')
    return merged, provenance


def _start_chain(source: str) -> Tuple[Tuple[Path, str], ...]:
    try:
        path = Path(source)
        if path.is_file():
            return ((path.resolve(), source),)
    except (OSError, ValueError, RuntimeError):
        pass
    return ()


def _source_dir(source: str) -> Path:
    try:
        return Path(source).resolve().parent
    except (OSError, ValueError, RuntimeError):
        return Path.cwd()


# --------------------------------------------------------------------------- field parsing


def _mapping(ctx: _Ctx, value: Any, path: str, required: Sequence[str] = (),
             optional: Sequence[str] = ()) -> Dict[str, Any]:
    """Check that ``value`` is a mapping with only the allowed keys and all required ones."""
    if not isinstance(value, dict):
        ctx.fail(path or '(top level)', 'a mapping', _desc(value))
    allowed = tuple(required) + tuple(optional)
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            ctx.fail(_join(path, _key_text(key)), f'one of the keys [{", ".join(allowed)}]',
                     f'the unknown key {_clip(repr(key), 40)}')
    for key in required:
        if key not in value:
            ctx.fail(_join(path, key), 'a value (the key is required)', 'nothing')
    return value


def _range_text(gt=None, ge=None, lt=None, le=None) -> str:
    parts = []
    if gt is not None:
        parts.append(f'> {_fmt(gt)}')
    if ge is not None:
        parts.append(f'>= {_fmt(ge)}')
    if lt is not None:
        parts.append(f'< {_fmt(lt)}')
    if le is not None:
        parts.append(f'<= {_fmt(le)}')
    return ' and '.join(parts)


def _in_range(x, gt=None, ge=None, lt=None, le=None) -> bool:
    return ((gt is None or x > gt) and (ge is None or x >= ge)
            and (lt is None or x < lt) and (le is None or x <= le))


def _number(ctx: _Ctx, value: Any, path: str, gt=None, ge=None, lt=None,
            le=None) -> float:
    """Return ``value`` as a finite float (ints accepted, bools not) within the bounds."""
    bounds = _range_text(gt, ge, lt, le)
    expected = 'a finite number' + (f' {bounds}' if bounds else '')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        ctx.fail(path, expected, _desc(value) + _number_hint(value))
    try:
        x = float(value)
    except OverflowError:
        ctx.fail(path, expected, _desc(value))
    if not math.isfinite(x) or not _in_range(x, gt, ge, lt, le):
        ctx.fail(path, expected, _desc(value))
    return x


def _number_hint(value: Any) -> str:
    """Explain a number that YAML read as a string (``1e-3`` needs a dot: ``1.0e-3``)."""
    if isinstance(value, str):
        try:
            finite = math.isfinite(float(value))
        except ValueError:
            finite = False
        if not finite:
            return ''
        return ' (quoted, or an exponent without a dot: YAML wants 1.0e-3, not 1e-3)'
    return ''


def _integer(ctx: _Ctx, value: Any, path: str, gt=None, ge=None, lt=None, le=None) -> int:
    """Return ``value`` as an int (not a bool, not a float) within the bounds."""
    bounds = _range_text(gt, ge, lt, le)
    expected = 'an integer' + (f' {bounds}' if bounds else '')
    if isinstance(value, bool) or not isinstance(value, int):
        ctx.fail(path, expected, _desc(value))
    if not _in_range(value, gt, ge, lt, le):
        ctx.fail(path, expected, _desc(value))
    return int(value)


def _string(ctx: _Ctx, value: Any, path: str, pattern: Optional[re.Pattern] = None,
            expected: str = 'a string') -> str:
    if not isinstance(value, str) or (pattern is not None and not pattern.fullmatch(value)):
        ctx.fail(path, expected, _desc(value))
    return value


def _boolean(ctx: _Ctx, value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        ctx.fail(path, 'true or false', _desc(value))
    return value


def _choice(ctx: _Ctx, value: Any, path: str, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        ctx.fail(path, f'one of [{", ".join(choices)}]', _desc(value))
    return value


def _list(ctx: _Ctx, value: Any, path: str, expected: str, min_len: int = 0,
          max_len: Optional[int] = None) -> list:
    if not isinstance(value, (list, tuple)):
        ctx.fail(path, expected, _desc(value))
    if len(value) < min_len or (max_len is not None and len(value) > max_len):
        ctx.fail(path, expected, f'{len(value)} items')
    return list(value)


def _point(ctx: _Ctx, value: Any, path: str) -> Point:
    items = _list(ctx, value, path, 'a point [x, y]', 2, 2)
    return (_number(ctx, items[0], _join(path, 0)), _number(ctx, items[1], _join(path, 1)))


def _angle_pair(ctx: _Ctx, value: Any, path: str, hi: float) -> Tuple[float, float]:
    expected = f'a pair [lo, hi] of degrees with 0 <= lo < hi <= {_fmt(hi)}'
    items = _list(ctx, value, path, expected, 2, 2)
    lo_deg = _number(ctx, items[0], _join(path, 0), ge=0.0, le=hi)
    hi_deg = _number(ctx, items[1], _join(path, 1), ge=0.0, le=hi)
    if not lo_deg < hi_deg:
        ctx.fail(path, expected, f'[{_fmt(lo_deg)}, {_fmt(hi_deg)}]')
    return math.radians(lo_deg), math.radians(hi_deg)


# --------------------------------------------------------------------------- sections


def _units(ctx: _Ctx, raw: Any) -> Tuple[Units, float]:
    sec = _mapping(ctx, raw, 'units', ('time', 'step_s'), ('length', 'metres_per_unit'))
    length = _string(ctx, sec.get('length', 'px'), 'units.length', _LENGTH_UNIT_RE,
                     'a unit name of letters (e.g. px)')
    metres = _number(ctx, sec.get('metres_per_unit', 0.001), 'units.metres_per_unit', gt=0.0)
    time_unit = _choice(ctx, sec['time'], 'units.time', TIME_UNITS)
    step_s = _number(ctx, sec['step_s'], 'units.step_s', gt=0.0)
    per = step_s if time_unit == 'step' else 1.0
    return Units(length=length, metres_per_unit=metres, step_s=step_s), per


def _arena(ctx: _Ctx, raw: Any) -> Arena:
    sec = _mapping(ctx, raw, 'arena', ('size',), ('walls', 'contacts'))
    size = _list(ctx, sec['size'], 'arena.size', 'a size [width, height]', 2, 2)
    width = _number(ctx, size[0], 'arena.size[0]', gt=0.0)
    height = _number(ctx, size[1], 'arena.size[1]', gt=0.0)
    walls = _mapping(ctx, sec.get('walls', {}), 'arena.walls', (),
                     ('x_min', 'x_max', 'y_min', 'y_max'))
    x_min = _number(ctx, walls.get('x_min', 0.0), 'arena.walls.x_min', ge=0.0, lt=width)
    x_max = _number(ctx, walls.get('x_max', width), 'arena.walls.x_max', gt=x_min, le=width)
    y_min = _number(ctx, walls.get('y_min', 0.0), 'arena.walls.y_min', ge=0.0, lt=height)
    y_max = _number(ctx, walls.get('y_max', height), 'arena.walls.y_max', gt=y_min,
                    le=height)
    contacts = _choice(ctx, sec.get('contacts', 'solid'), 'arena.contacts', CONTACT_RULES)
    return Arena(width=width, height=height, x_min=x_min, x_max=x_max, y_min=y_min,
                 y_max=y_max, contacts=contacts)


def _robots(ctx: _Ctx, raw: Any) -> Tuple[Tuple[Robot, ...], float]:
    sec = _mapping(ctx, raw, 'robots', ('radius', 'start'), ('heading_deg', 'laser', 'base'))
    radius = _number(ctx, sec['radius'], 'robots.radius', gt=0.0)
    heading_deg = _number(ctx, sec.get('heading_deg', 0.0), 'robots.heading_deg')
    starts = _list(ctx, sec['start'], 'robots.start',
                   f'a list of 2 to {_MAX_ROBOTS} start poses [x, y] or [x, y, heading_deg]',
                   2, _MAX_ROBOTS)
    robots = []
    for k, item in enumerate(starts):
        path = _join('robots.start', k)
        pose = _list(ctx, item, path, 'a start pose [x, y] or [x, y, heading_deg]', 2, 3)
        x = _number(ctx, pose[0], _join(path, 0))
        y = _number(ctx, pose[1], _join(path, 1))
        h_deg = _number(ctx, pose[2], _join(path, 2)) if len(pose) == 3 else heading_deg
        robots.append(Robot(id=k + 1, x=x, y=y, heading=wrap_angle(math.radians(h_deg))))
    lasers = sec.get('laser', True)
    if isinstance(lasers, list):
        if len(lasers) != len(robots):
            ctx.fail('robots.laser', f'true, false or one of them per robot ({len(robots)})',
                     f'a list of {len(lasers)}')
        lasers = [_boolean(ctx, v, _join('robots.laser', k)) for k, v in enumerate(lasers)]
    else:
        lasers = [_boolean(ctx, lasers, 'robots.laser')] * len(robots)
    robots = [replace(robot, laser=has) for robot, has in zip(robots, lasers)]
    bases = sec.get('base', 'ideal')
    if isinstance(bases, list):
        if len(bases) != len(robots):
            ctx.fail('robots.base', f'one of {", ".join(BASE_MODELS)} or one of them per robot '
                     f'({len(robots)})', f'a list of {len(bases)}')
        bases = [_choice(ctx, v, _join('robots.base', k), BASE_MODELS)
                 for k, v in enumerate(bases)]
    else:
        bases = [_choice(ctx, bases, 'robots.base', BASE_MODELS)] * len(robots)
    robots = [replace(robot, base=base) for robot, base in zip(robots, bases)]
    return tuple(robots), radius


def _matrix(ctx: _Ctx, value: Any, path: str, n: int, expected: str) -> List[list]:
    if not isinstance(value, (list, tuple)):
        ctx.fail(path, expected, _desc(value))
    if len(value) != n:
        ctx.fail(path, expected, f'{len(value)} rows')
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, (list, tuple)):
            ctx.fail(_join(path, i), f'a row of {n} entries', _desc(row))
        if len(row) != n:
            ctx.fail(_join(path, i), f'a row of {n} entries', f'{len(row)} entries')
        rows.append(list(row))
    return rows


def _adjacency(ctx: _Ctx, value: Any, n: int) -> Tuple[Tuple[int, ...], ...]:
    path = 'communication.adjacency'
    rows = _matrix(ctx, value, path, n, f'a {n}x{n} matrix of 0/1 (one row per robot)')
    matrix = []
    for i, row in enumerate(rows):
        out = []
        for j, entry in enumerate(row):
            here = _join(_join(path, i), j)
            if isinstance(entry, bool) or not isinstance(entry, int) or entry not in (0, 1):
                ctx.fail(here, '0 or 1', _desc(entry))
            if i == j and entry != 0:
                ctx.fail(here, '0 on the diagonal (a robot does not receive itself)',
                         _desc(entry))
            out.append(int(entry))
        if not any(out):
            ctx.fail(_join(path, i), f'at least one neighbour for robot {i + 1}',
                     'a row of zeros')
        matrix.append(tuple(out))
    forward = _reachable(matrix, 0, receives=True)
    backward = _reachable(matrix, 0, receives=False)
    problems = []
    if len(forward) < n:
        lost = [k + 1 for k in range(n) if k not in forward]
        problems.append(f'robots {lost} unreachable from robot 1 (no chain of links carries '
                        f'its broadcast to them)')
    if len(backward) < n:
        lost = [k + 1 for k in range(n) if k not in backward]
        problems.append(f'robot 1 unreachable from robots {lost}')
    if problems:
        ctx.fail(path, 'a strongly connected graph (A[i][j] = 1: robot i+1 receives '
                 'robot j+1)', '; '.join(problems))
    return tuple(matrix)


def _reachable(matrix: Sequence[Sequence[int]], start: int, receives: bool) -> set:
    """Return the robots that ``start``'s broadcast reaches (not ``receives``: that reach it)."""
    n = len(matrix)
    seen = {start}
    todo = [start]
    while todo:
        k = todo.pop()
        for other in range(n):
            link = matrix[other][k] if receives else matrix[k][other]
            if link and other not in seen:
                seen.add(other)
                todo.append(other)
    return seen


def _link_delay(ctx: _Ctx, value: Any, n: int) -> Tuple[Tuple[float, ...], ...]:
    path = 'communication.link_delay_s'
    if not isinstance(value, (list, tuple)):
        delay = _number(ctx, value, path, ge=0.0)
        return tuple(tuple(0.0 if i == j else delay for j in range(n)) for i in range(n))
    rows = _matrix(ctx, value, path, n, f'a number >= 0 or a {n}x{n} matrix of them')
    out = []
    for i, row in enumerate(rows):
        out.append(tuple(0.0 if i == j else _number(ctx, entry, _join(_join(path, i), j),
                                                    ge=0.0)
                         for j, entry in enumerate(row)))
    return tuple(out)


def _polygons(ctx: _Ctx, value: Any, path: str, arena: Arena) -> Tuple[Polygon, ...]:
    items = _list(ctx, value, path, 'a list of {box: [x0, x1, y0, y1]} or {polygon: [...]}')
    out = []
    for k, item in enumerate(items):
        here = _join(path, k)
        sec = _mapping(ctx, item, here, (), ('box', 'polygon'))
        if len(sec) != 1:
            ctx.fail(here, 'exactly one of the keys [box, polygon]',
                     'both' if sec else 'neither')
        if 'box' in sec:
            out.append(_box(ctx, sec['box'], _join(here, 'box')))
        else:
            out.append(_polygon(ctx, sec['polygon'], _join(here, 'polygon')))
        for x, y in out[-1]:
            if not (arena.x_min <= x <= arena.x_max and arena.y_min <= y <= arena.y_max):
                ctx.fail(here, f'a shape inside the arena interior x {_fmt(arena.x_min)}..'
                         f'{_fmt(arena.x_max)}, y {_fmt(arena.y_min)}..{_fmt(arena.y_max)}',
                         f'the vertex ({_fmt(x)}, {_fmt(y)}) outside it')
    return tuple(out)


def _box(ctx: _Ctx, value: Any, path: str) -> Polygon:
    expected = 'a box [x0, x1, y0, y1] with x0 < x1 and y0 < y1'
    items = _list(ctx, value, path, expected, 4, 4)
    x0, x1, y0, y1 = (_number(ctx, v, _join(path, k)) for k, v in enumerate(items))
    if not (x0 < x1 and y0 < y1):
        ctx.fail(path, expected, f'[{_fmt(x0)}, {_fmt(x1)}, {_fmt(y0)}, {_fmt(y1)}]')
    return box_polygon(x0, x1, y0, y1)


def _polygon(ctx: _Ctx, value: Any, path: str) -> Polygon:
    items = _list(ctx, value, path, f'a list of 3 to {_MAX_VERTICES} vertices [x, y]', 3,
                  _MAX_VERTICES)
    poly = [_point(ctx, item, _join(path, k)) for k, item in enumerate(items)]
    n = len(poly)
    for k in range(n):
        if poly[k] == poly[(k + 1) % n]:
            ctx.fail(_join(path, k), 'distinct consecutive vertices',
                     f'vertex {k} repeated as vertex {(k + 1) % n}')
    area = polygon_area(poly)
    if abs(area) <= _EPS:
        ctx.fail(path, 'a simple polygon with a non-zero area', 'zero area')
    crossing = self_intersection(poly)
    if crossing is not None:
        ctx.fail(path, 'a simple polygon (no edges crossing or touching)',
                 f'edges {crossing[0]} and {crossing[1]} intersecting')
    if area < 0.0:
        poly.reverse()
    return tuple(poly)


def _per_second(ctx: _Ctx, value: float, path: str, factor: float) -> float:
    """Convert a per-time-unit value (``factor`` = time unit in s, to a power) to per s."""
    try:
        out = value / factor
    except (ZeroDivisionError, OverflowError):
        out = math.inf
    if not math.isfinite(out):
        ctx.fail(path, 'a value that stays finite in per-second units', _fmt(value))
    return out


def _motion(ctx: _Ctx, raw: Any, per: float, step_s: float) -> MotionLimits:
    sec = _mapping(ctx, raw, 'motion', ('v_max', 'accel', 'decel'),
                   ('v_min', 'turn_rate_max_deg'))
    v_max = _number(ctx, sec['v_max'], 'motion.v_max', gt=0.0)
    v_min = _number(ctx, sec.get('v_min', -v_max), 'motion.v_min', le=0.0)
    accel = _number(ctx, sec['accel'], 'motion.accel', gt=0.0)
    decel = _number(ctx, sec['decel'], 'motion.decel', gt=0.0)
    if 'turn_rate_max_deg' in sec:
        turn = _number(ctx, sec['turn_rate_max_deg'], 'motion.turn_rate_max_deg', gt=0.0)
        omega = _per_second(ctx, math.radians(turn), 'motion.turn_rate_max_deg', per)
    else:
        omega = _per_second(ctx, math.radians(_DEFAULT_TURN_RATE_DEG_PER_STEP),
                            'units.step_s', step_s)
    return MotionLimits(v_max=_per_second(ctx, v_max, 'motion.v_max', per),
                        v_min=_per_second(ctx, v_min, 'motion.v_min', per),
                        accel=_per_second(ctx, accel, 'motion.accel', per * per),
                        decel=_per_second(ctx, decel, 'motion.decel', per * per),
                        omega_max=omega)


def _consensus(ctx: _Ctx, raw: Any, per: float, processing_delay: float,
               step_s: float) -> ConsensusParams:
    sec = _mapping(ctx, raw, 'consensus', ('ccr', 'step_min', 'step_max', 'b1', 'b2',
                                           'phi_b_deg'),
                   ('peer_gain', 'backtrack_max_steps', 'turn_side', 'peer_timeout_s',
                    'history_timeout_s', 'finish_brake', 'slow_turns', 'backtrack_growth'))
    ccr = _number(ctx, sec['ccr'], 'consensus.ccr', gt=0.0)
    step_min = _integer(ctx, sec['step_min'], 'consensus.step_min', ge=0, lt=_MAX_STEPS)
    step_max = _integer(ctx, sec['step_max'], 'consensus.step_max', gt=step_min,
                        le=_MAX_STEPS)
    b1 = _integer(ctx, sec['b1'], 'consensus.b1', ge=1, le=_MAX_STEPS)
    b2 = _integer(ctx, sec['b2'], 'consensus.b2', ge=1, le=_MAX_STEPS)
    phi_b = _number(ctx, sec['phi_b_deg'], 'consensus.phi_b_deg', gt=0.0, le=180.0)
    if 'peer_gain' in sec:
        gain = _per_second(ctx, _number(ctx, sec['peer_gain'], 'consensus.peer_gain', gt=0.0),
                           'consensus.peer_gain', per)
    else:
        gain = _DEFAULT_PEER_GAIN_PER_S
    cap = _integer(ctx, sec.get('backtrack_max_steps', 4 * b1), 'consensus.backtrack_max_steps',
                   ge=b1, le=4 * _MAX_STEPS)
    turn_side = _choice(ctx, sec.get('turn_side', 'left'), 'consensus.turn_side', TURN_SIDES)
    timeout = _number(ctx, sec.get('peer_timeout_s', 1.5 * step_s), 'consensus.peer_timeout_s',
                      gt=0.0, le=3600.0)
    history_timeout = _number(ctx, sec.get('history_timeout_s', _DEFAULT_HISTORY_TIMEOUT_S),
                              'consensus.history_timeout_s', gt=0.0, le=_MAX_STEPS * step_s)
    finish_brake = _boolean(ctx, sec.get('finish_brake', False), 'consensus.finish_brake')
    slow_turns = _boolean(ctx, sec.get('slow_turns', False), 'consensus.slow_turns')
    growth = _number(ctx, sec.get('backtrack_growth', 1.0), 'consensus.backtrack_growth',
                     ge=1.0, le=4.0)
    return ConsensusParams(ccr=ccr, step_min=step_min, step_max=step_max, b1=b1, b2=b2,
                           phi_b=math.radians(phi_b), processing_delay_s=processing_delay,
                           peer_gain=gain, backtrack_max_steps=cap, turn_side=turn_side,
                           peer_timeout_s=timeout, history_timeout_s=history_timeout,
                           finish_brake=finish_brake, slow_turns=slow_turns,
                           backtrack_growth=growth)


def _laser(ctx: _Ctx, raw: Any) -> LaserParams:
    d = LaserParams()
    sec = _mapping(ctx, raw, 'laser', (), ('beams', 'fov_deg', 'range_max', 'range_min',
                                           'mount', 'rear'))
    beams = _integer(ctx, sec.get('beams', d.beams), 'laser.beams', ge=2, le=_MAX_BEAMS)
    fov = _number(ctx, sec.get('fov_deg', math.degrees(d.fov)), 'laser.fov_deg', gt=0.0,
                  le=360.0)
    range_min = _number(ctx, sec.get('range_min', d.range_min), 'laser.range_min', ge=0.0)
    range_max = _number(ctx, sec.get('range_max', d.range_max), 'laser.range_max',
                        gt=range_min)
    mount = d.mount
    if 'mount' in sec:
        values = _list(ctx, sec['mount'], 'laser.mount', 'a mount [x, y, yaw_deg]', 3, 3)
        mount = (_number(ctx, values[0], 'laser.mount[0]'),
                 _number(ctx, values[1], 'laser.mount[1]'),
                 math.radians(_number(ctx, values[2], 'laser.mount[2]', ge=-180.0,
                                      le=180.0)))
    rear = _boolean(ctx, sec.get('rear', d.rear), 'laser.rear')
    return LaserParams(beams=beams, fov=math.radians(fov), range_max=range_max,
                       range_min=range_min, mount=mount, rear=rear)


def _avoidance(ctx: _Ctx, raw: Any, radius: float) -> AvoidanceParams:
    d = AvoidanceParams()
    keys = ('halt_distance', 'front_distance', 'front_half_angle_deg', 'sector_deg',
            'corridor_half_width', 'corridor_angles_deg', 'side_distance', 'side_angles_deg',
            'min_turn_deg', 'max_turn_deg', 'reference', 'neighbours', 'clearance',
            'other_way', 'turn_guard', 'margin', 'commit_turn', 'goal_bound')
    sec = _mapping(ctx, raw, 'avoidance', (), keys)
    reference = _choice(ctx, sec.get('reference', d.reference), 'avoidance.reference',
                        AVOIDANCE_REFERENCES)

    def length(key, default):
        if key not in sec:
            return default
        return _number(ctx, sec[key], _join('avoidance', key), gt=0.0)

    def degrees(key, default, **bounds):
        if key not in sec:
            return default
        return math.radians(_number(ctx, sec[key], _join('avoidance', key), **bounds))

    def pair(key, default):
        if key not in sec:
            return default
        return _angle_pair(ctx, sec[key], _join('avoidance', key), 180.0)

    corridor = pair('corridor_angles_deg', (d.corridor_min_angle, d.corridor_max_angle))
    side = pair('side_angles_deg', (d.side_min_angle, d.side_max_angle))
    min_turn = degrees('min_turn_deg', d.min_turn, ge=0.0, le=180.0)
    max_turn = degrees('max_turn_deg', d.max_turn, gt=0.0, le=180.0)
    if min_turn > max_turn:
        ctx.fail('avoidance.min_turn_deg',
                 f'at most max_turn_deg = {_fmt(math.degrees(max_turn))}',
                 _fmt(math.degrees(min_turn)))
    params = AvoidanceParams(
        halt_distance=length('halt_distance', d.halt_distance),
        front_distance=length('front_distance', d.front_distance),
        front_half_angle=degrees('front_half_angle_deg', d.front_half_angle, gt=0.0, le=180.0),
        sector_width=degrees('sector_deg', d.sector_width, gt=0.0, le=180.0),
        corridor_half_width=length('corridor_half_width', d.corridor_half_width),
        corridor_min_angle=corridor[0], corridor_max_angle=corridor[1],
        side_distance=length('side_distance', d.side_distance),
        side_min_angle=side[0], side_max_angle=side[1],
        min_turn=min_turn, max_turn=max_turn,
        neighbours=_boolean(ctx, sec.get('neighbours', d.neighbours), 'avoidance.neighbours'),
        other_way=_boolean(ctx, sec.get('other_way', d.other_way), 'avoidance.other_way'),
        turn_guard=_boolean(ctx, sec.get('turn_guard', d.turn_guard), 'avoidance.turn_guard'),
        commit_turn=_boolean(ctx, sec.get('commit_turn', d.commit_turn),
                             'avoidance.commit_turn'),
        goal_bound=_boolean(ctx, sec.get('goal_bound', d.goal_bound), 'avoidance.goal_bound'))
    # From the body edge: the rules compare ranges from the centre, so add the radius.
    if reference == 'edge':
        params = params.from_edge(radius)
    clearance = _number(ctx, sec.get('clearance', d.clearance), 'avoidance.clearance',
                        ge=0.0)
    if clearance:
        params = replace(params, clearance=clearance)
    margin = _number(ctx, sec.get('margin', d.margin), 'avoidance.margin', ge=0.0)
    if margin:
        params = replace(params, halt_distance=params.halt_distance + margin * radius,
                         margin=margin)
    return params


def _run(ctx: _Ctx, raw: Any) -> Tuple[str, int]:
    sec = _mapping(ctx, raw, 'run', (), ('behaviour', 'seed'))
    behaviour = _choice(ctx, sec.get('behaviour', 'backtracking'), 'run.behaviour', BEHAVIOURS)
    seed = _integer(ctx, sec.get('seed', 0), 'run.seed', ge=0, lt=2 ** 32)
    return behaviour, seed


def _paper(ctx: _Ctx, raw: Any) -> PaperReference:
    sec = _mapping(ctx, raw, 'paper', (), ('case', 'zones', 'time_s', 'backtracks_last'))
    case = _string(ctx, sec.get('case', ''), 'paper.case')
    zones = _number(ctx, sec.get('zones', 0.0), 'paper.zones', ge=0.0, le=1.0)
    times = _mapping(ctx, sec.get('time_s', {}), 'paper.time_s', (), BEHAVIOURS)
    time_s = []
    for behaviour in BEHAVIOURS:
        if behaviour in times:
            value = times[behaviour]
            path = _join('paper.time_s', behaviour)
            if value is not None:
                value = _number(ctx, value, path, gt=0.0)
            time_s.append((behaviour, value))
    last = sec.get('backtracks_last')
    if last is not None:
        last = _integer(ctx, last, 'paper.backtracks_last', ge=0)
    return PaperReference(case=case, zones=zones, time_s=tuple(time_s), backtracks_last=last)


def _check_robots(ctx: _Ctx, robots: Sequence[Robot], radius: float, arena: Arena,
                  obstacles: Sequence[Polygon]) -> None:
    lo_x, hi_x = arena.x_min + radius, arena.x_max - radius
    lo_y, hi_y = arena.y_min + radius, arena.y_max - radius
    for k, robot in enumerate(robots):
        path = _join('robots.start', k)
        if not (lo_x <= robot.x <= hi_x and lo_y <= robot.y <= hi_y):
            ctx.fail(path, f'a position inside the interior less the radius {_fmt(radius)}: '
                     f'x {_fmt(lo_x)}..{_fmt(hi_x)}, y {_fmt(lo_y)}..{_fmt(hi_y)}',
                     f'({_fmt(robot.x)}, {_fmt(robot.y)})')
        for m, poly in enumerate(obstacles):
            if disc_overlaps_polygon(robot.x, robot.y, radius - _EPS, poly):
                ctx.fail(path, f'a robot (radius {_fmt(radius)}) clear of every obstacle',
                         f'({_fmt(robot.x)}, {_fmt(robot.y)}) overlapping obstacles[{m}]')
    for k, robot in enumerate(robots):
        for m in range(k):
            other = robots[m]
            gap = math.hypot(robot.x - other.x, robot.y - other.y)
            if gap < 2.0 * radius - _EPS:
                ctx.fail(_join('robots.start', k),
                         f'robots at least 2 * radius = {_fmt(2.0 * radius)} apart',
                         f'{_fmt(gap)} from robots.start[{m}] (robot {m + 1})')


def _build(data: Dict, ctx: _Ctx) -> Scenario:
    top = _mapping(ctx, data, '', ('name', 'units', 'arena', 'robots', 'communication',
                                   'motion', 'consensus'),
                   ('description', 'laser', 'avoidance', 'run', 'paper', 'obstacles'))
    name = _string(ctx, top['name'], 'name', _NAME_RE, 'a name of [a-z0-9_]+')
    description = _string(ctx, top.get('description', ''), 'description')
    units, per = _units(ctx, top['units'])
    arena = _arena(ctx, top['arena'])
    robots, radius = _robots(ctx, top['robots'])
    n = len(robots)
    comm = _mapping(ctx, top['communication'], 'communication', ('adjacency',),
                    ('processing_delay_s', 'link_delay_s', 'zones'))
    adjacency = _adjacency(ctx, comm['adjacency'], n)
    processing = _number(ctx, comm.get('processing_delay_s', 0.1),
                         'communication.processing_delay_s', ge=0.0)
    link_delay = _link_delay(ctx, comm.get('link_delay_s', 0.0), n)
    zones = _polygons(ctx, comm.get('zones', []), 'communication.zones', arena)
    obstacles = _polygons(ctx, top.get('obstacles', []), 'obstacles', arena)
    motion = _motion(ctx, top['motion'], per, units.step_s)
    consensus = _consensus(ctx, top['consensus'], per, processing, units.step_s)
    laser = _laser(ctx, top.get('laser', {}))
    avoidance = _avoidance(ctx, top.get('avoidance', {}), radius)
    behaviour, seed = _run(ctx, top.get('run', {}))
    paper = _paper(ctx, top.get('paper', {}))
    _check_robots(ctx, robots, radius, arena, obstacles)
    if math.hypot(laser.mount[0], laser.mount[1]) >= radius:
        ctx.fail('laser.mount', f'a position inside the robot (radius {_fmt(radius)})',
                 f'({_fmt(laser.mount[0])}, {_fmt(laser.mount[1])})')
    return Scenario(name=name, source=ctx.source, units=units, arena=arena, robots=robots,
                    robot_radius=radius, adjacency=adjacency, link_delay_s=link_delay,
                    zones=zones, obstacles=obstacles, motion=motion, consensus=consensus,
                    laser=laser, avoidance=avoidance, behaviour=behaviour, seed=seed,
                    description=description, paper=paper)


# --------------------------------------------------------------------------- public API


def merged_scenario_dict(path: PathLike) -> Dict[str, Any]:
    """
    Return the raw mapping of a scenario file merged onto its ``extends`` bases.

    The result has no ``extends`` key and is not validated; feed it to
    :func:`scenario_from_dict` to validate it.
    """
    file_path = resolve_scenario_path(path)
    source = str(file_path)
    data = _read_yaml(file_path, source)
    merged, _ = _resolve_extends(data, source, _source_dir(source), _start_chain(source))
    return merged


def scenario_from_dict(data: Dict[str, Any], source: str = '<dict>') -> Scenario:
    """
    Validate a scenario mapping (as read from YAML) and build the :class:`Scenario`.

    ``source`` names the data in error messages and anchors a relative
    ``extends`` path (relative to the directory of ``source``).
    """
    source = str(source)
    merged, provenance = _resolve_extends(data, source, _source_dir(source),
                                          _start_chain(source))
    ctx = _Ctx(source, provenance)
    try:
        return _build(merged, ctx)
    except ScenarioError:
        raise
    except (RecursionError, OverflowError, ZeroDivisionError) as exc:
        raise ScenarioError(source, '', 'values a scenario can be built from',
                            type(exc).__name__) from None


def load_scenario(path: PathLike) -> Scenario:
    """
    Load, merge and validate a scenario file, given its path or its bare name.

    A bare name such as ``case_b_3pct`` is looked up with
    :func:`resolve_scenario_path`.
    """
    file_path = resolve_scenario_path(path)
    source = str(file_path)
    return scenario_from_dict(_read_yaml(file_path, source), source)


def installed_share_dirs() -> List[Path]:
    """
    Return the installed ``share/consensus_agent`` directories, as the ament index finds them.

    The ament resource index is a file layout: a prefix of ``AMENT_PREFIX_PATH``
    holds this package when
    ``<prefix>/share/ament_index/resource_index/packages/consensus_agent``
    exists, and its data is then in ``<prefix>/share/consensus_agent``
    (what ``ament_index_python.get_package_share_directory`` returns, read
    here without importing ROS).  The Python prefix is tried last, for a
    wheel installed without ROS.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out = []
    for prefix in prefixes:
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
        share = Path(prefix) / 'share' / PACKAGE
        if marker.is_file() and share.is_dir():
            out.append(share)
    return out


def config_dirs() -> List[Path]:
    """
    Return the directories searched for scenario names, in order.

    First ``config/`` next to the package (a source checkout), then the installed
    ``share/consensus_agent/config`` of :func:`installed_share_dirs`.
    """
    dirs = []
    repo = Path(__file__).resolve().parent.parent / 'config'
    if repo.is_dir():
        dirs.append(repo)
    for share in installed_share_dirs():
        config = share / 'config'
        if config.is_dir() and config.resolve() not in [d.resolve() for d in dirs]:
            dirs.append(config)
    return dirs


def resolve_scenario_path(name_or_path: PathLike) -> Path:
    """
    Return the file named by a path or by a bare scenario name.

    An existing file is returned as given.  A bare name (no directory part, with
    or without ``.yaml``) is looked up in :func:`config_dirs`.  Anything else
    raises :class:`ScenarioError`.
    """
    try:
        text = os.fspath(name_or_path)
    except TypeError:
        raise ScenarioError(repr(name_or_path), '', 'a scenario name or file path',
                            _desc(name_or_path)) from None
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    path = Path(text)
    try:
        if path.is_file():
            return path
        bare = text and os.sep not in text and '/' not in text and path.name not in ('.', '..')
    except (OSError, ValueError):
        bare = False
    if bare:
        stem = path.stem if path.suffix in ('.yaml', '.yml') else text
        for folder in config_dirs():
            for suffix in ('.yaml', '.yml'):
                candidate = folder / (stem + suffix)
                if candidate.is_file():
                    return candidate
    names = list_scenarios()
    raise ScenarioError(text, '', f'an existing scenario file or one of the names '
                        f'[{", ".join(names)}]', 'no such file')


def list_scenarios() -> List[str]:
    """
    Return the names of the scenario files in :func:`config_dirs`, sorted.

    Only files whose top level looks like a scenario (a ``name`` key and only
    scenario sections) are listed, so ROS parameter files in the same directory
    are left out.
    """
    names = set()
    for folder in config_dirs():
        for path in sorted(folder.glob('*.y*ml')):
            if path.suffix not in ('.yaml', '.yml') or path.stem in names:
                continue
            try:
                data = yaml.load(path.read_text(encoding='utf-8'), Loader=_UniqueKeyLoader)
            except (OSError, ValueError, yaml.YAMLError):
                continue
            if (isinstance(data, dict) and 'name' in data
                    and all(isinstance(k, str) and k in TOP_KEYS for k in data)):
                names.add(path.stem)
    return sorted(names)


def zone_fraction(scenario: Scenario) -> float:
    """
    Return the fraction of the arena interior covered by no-comm zones.

    The union of the zones is clipped to the interior and its area divided by
    the interior area.  Overlapping zones count once.  The area is exact (up to
    rounding) for any simple polygons, boxes included: it is computed by
    vertical-slab decomposition (cuts at every vertex and edge crossing, where
    the cross-section length is linear within each slab).
    """
    a = scenario.arena
    return union_area(scenario.zones, a.x_min, a.x_max, a.y_min, a.y_max) / a.interior_area


def describe(scenario: Scenario) -> str:
    """Return a one-paragraph human summary of a scenario."""
    a = scenario.arena
    u = scenario.units.length
    c = scenario.consensus
    m = scenario.motion
    text = (
        f'{scenario.name}: {scenario.n} robots (radius {_fmt(scenario.robot_radius)} {u}) in '
        f'a {_fmt(a.x_max - a.x_min)} x {_fmt(a.y_max - a.y_min)} {u} interior of a '
        f'{_fmt(a.width)} x {_fmt(a.height)} {u} arena; {len(scenario.zones)} no-comm '
        f'zone(s) covering {100.0 * zone_fraction(scenario):.2f}% of the interior and '
        f'{len(scenario.obstacles)} obstacle(s); behaviour {scenario.behaviour}, '
        f'ccr {_fmt(c.ccr)} {u}, v_max {_fmt(m.v_max)} {u}/s, accel {_fmt(m.accel)} {u}/s^2, '
        f'decel {_fmt(m.decel)} {u}/s^2, step {_fmt(scenario.step_s)} s, step_min '
        f'{c.step_min}, step_max {c.step_max} ({_fmt(c.step_max * scenario.step_s)} s), '
        f'b1 {c.b1}, b2 {c.b2}, phi_b {_fmt(math.degrees(c.phi_b))} deg; contacts '
        f'{a.contacts}, avoidance from the robot {scenario.avoidance.reference}.')
    paper = scenario.paper
    if paper.case:
        times = ', '.join(f'{b} {"no consensus" if t is None else _fmt(t) + " s"}'
                          for b, t in paper.time_s)
        text += f' Paper case {paper.case} ({100.0 * paper.zones:g}% zones)'
        text += f': {times}.' if times else '.'
    return text
