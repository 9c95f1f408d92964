"""
Laser-sector obstacle avoidance (paper section 5).

The rules look at a planar scan in front of the robot, given as plain arrays
of ranges and beam angles (radians, relative to the robot's heading, positive
to the left) so that a ``sensor_msgs/LaserScan`` can feed them directly.
Readings that are NaN, negative, below ``range_min`` or above ``range_max``
are invalid and ignored (a LaserScan's ``inf`` means "nothing in range").

In priority order, the first rule that fires decides:

1. something within ``halt_distance`` anywhere in +-90 deg: halt, and turn in
   place away from it (``max_turn`` a step) so that a robot in contact can
   escape once the contact is behind it;
2. something within ``front_distance`` in +-2 deg of the heading: turn to the
   nearest free 4 deg sector;
3. something inside the robot's corridor (lateral offset r sin(theta) below
   ``corridor_half_width``) at 3..60 deg: turn away by the least angle that
   clears it, 1..30 deg;
4. something within ``side_distance`` at 61..90 deg: turn 30 deg away.

The rules are evaluated in the frame of the *intended* heading (the present
heading plus the turn the behaviour asked for), so that steering toward the
goal and steering around an obstacle do not undo each other from one step to
the next.  The result is a total heading change for this step, at most
``max_turn`` either way.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

from consensus_agent import avoidance_kernels
from consensus_agent.compiled import use_compiled
from consensus_agent.scenario import AvoidanceParams
import numpy as np

RULE_NONE, RULE_HALT, RULE_FRONT, RULE_CORRIDOR, RULE_SIDE = 0, 1, 2, 3, 4
RULE_NAMES = ('none', 'halt', 'front', 'corridor', 'side')


@dataclass(frozen=True)
class AvoidanceResult:
    """What the avoidance rules decided for one step."""

    turn: float     # total heading change for this step, rad (+ = left)
    halt: bool      # brake to a standstill
    rule: int       # RULE_* that fired, RULE_NONE if none


def valid_ranges(ranges, range_min: float, range_max: float) -> np.ndarray:
    """Return the ranges with every invalid reading replaced by +inf."""
    r = np.asarray(ranges, dtype=float)
    with np.errstate(invalid='ignore'):
        ok = np.isfinite(r) & (r >= max(range_min, 0.0)) & (r <= range_max)
    return np.where(ok, r, np.inf)


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def free_sector_offset(r: np.ndarray, rel: np.ndarray, view: tuple, prefer: float,
                       params: AvoidanceParams) -> float:
    """
    Return the offset of the nearest 4 deg sector with nothing within reach.

    ``rel`` are the beam angles relative to the intended heading, ``view`` the
    (low, high) span of those angles that the scan covers.  Sectors are centred
    at multiples of ``sector_width``; the one straight ahead is the blocked one.
    Ties go to the side of ``prefer`` (left when zero).  When no sector is free
    the one whose nearest reading is farthest away is chosen.
    """
    width = params.sector_width
    count = int(math.floor(math.pi / 2.0 / width))
    m = np.arange(1, count + 1, dtype=float)
    side = 1.0 if prefer >= 0.0 else -1.0
    centres = (np.column_stack([side * m, -side * m]) * width).ravel()
    centres = centres[(centres - width / 2 >= view[0]) & (centres + width / 2 <= view[1])]
    if len(centres) == 0:
        return 0.0
    member = np.abs(rel[None, :] - centres[:, None]) <= width / 2.0 + 1e-9
    nearest = np.where(member, r[None, :], np.inf).min(axis=1)
    free = nearest > params.front_distance
    if free.any():
        return float(centres[int(np.argmax(free))])
    return float(centres[int(np.argmax(nearest))])


def _rules(r: np.ndarray, rel: np.ndarray, view: tuple, prefer: float,
           params: AvoidanceParams):
    """Evaluate rules 2-4 in one frame; return (rule, turn relative to that frame)."""
    absrel = np.abs(rel)
    front = absrel <= params.front_half_angle + 1e-9
    if np.any(r[front] <= params.front_distance):
        return RULE_FRONT, free_sector_offset(r, rel, view, prefer, params)

    corridor = (absrel >= params.corridor_min_angle - 1e-9) & \
        (absrel <= params.corridor_max_angle + 1e-9)
    width = params.corridor_half_width
    with np.errstate(invalid='ignore'):
        hits = corridor & (r * np.sin(absrel) < width)
    if hits.any():
        # Least turn that takes the nearest hit out of the corridor, + min_turn.
        i = int(np.argmin(np.where(hits, r, np.inf)))
        clear_angle = math.asin(min(1.0, width / r[i]))
        needed = clear_angle - absrel[i] + params.min_turn
        needed = max(params.min_turn, min(params.max_turn, needed))
        return RULE_CORRIDOR, (-needed if rel[i] > 0.0 else needed)

    side = (absrel >= params.side_min_angle - 1e-9) & \
        (absrel <= params.side_max_angle + 1e-9) & (r <= params.side_distance)
    if side.any():
        i = int(np.argmin(np.where(side, r, np.inf)))
        return RULE_SIDE, (-params.max_turn if rel[i] > 0.0 else params.max_turn)
    return RULE_NONE, 0.0


def halt_reach(angles: np.ndarray, params: AvoidanceParams, stopping_distance: float,
               speed_fraction: float = 0.0) -> np.ndarray:
    """
    Return rule 1's reach along each beam: how near something may be before a halt.

    ``halt_distance`` plus the stopping distance scaled by cos(theta) (so that
    a robot at speed stops before it touches; at rest this is the paper's
    rule), plus ``clearance`` times ``speed_fraction`` (|v| / v_max, ours).
    """
    reach = params.halt_distance + max(stopping_distance, 0.0) * np.maximum(np.cos(angles), 0.0)
    if params.clearance:
        reach = reach + params.clearance * speed_fraction
    return reach


def in_halt_reach(r: np.ndarray, angles: np.ndarray, params: AvoidanceParams,
                  stopping_distance: float, speed_fraction: float = 0.0) -> np.ndarray:
    """Return which readings are within rule 1's reach and +-``side_max_angle``."""
    return (np.abs(angles) <= params.side_max_angle + 1e-9) & \
        (r <= halt_reach(angles, params, stopping_distance, speed_fraction))


def _limited(turn: float, params: AvoidanceParams) -> float:
    return max(-params.max_turn, min(params.max_turn, turn))


def committed_turn(touching_angles: np.ndarray, side: int, params: AvoidanceParams) -> float:
    """
    Return rule 1's turn ``side``-wards (+1 left) that puts what it reaches behind.

    The least turn that takes every reading in reach (at ``touching_angles``)
    past ``side_max_angle`` on the far side, plus ``min_turn``, within
    ``min_turn`` .. ``max_turn``: turning in whole ``max_turn`` steps could
    step over a narrow way out between two things and circle for good.
    """
    return _committed_turn(float(np.max(touching_angles)), float(np.min(touching_angles)),
                           side, params)


def _committed_turn(a_max: float, a_min: float, side: int, params: AvoidanceParams) -> float:
    """Return :func:`committed_turn` of readings in reach from ``a_min`` to ``a_max``."""
    if side > 0:
        need = a_max + params.side_max_angle + params.min_turn
    else:
        need = params.side_max_angle - a_min + params.min_turn
    return math.copysign(max(params.min_turn, min(params.max_turn, need)), side)


def halt_side_after(result: Optional[AvoidanceResult], side: int, steps_left: int,
                    hold_steps: int) -> Tuple[int, int]:
    """
    Return (way, steps left) of rule 1's commitment after a step (``commit_turn``).

    ``result`` is this step's avoidance (None where the rules did not run),
    ``side`` and ``steps_left`` the commitment before it.  A rule-1 turn
    commits to its way for ``hold_steps`` steps (the caller's: the steps it
    takes to brake from full speed); each step without one counts down, and
    at zero the commitment ends.  So a robot that rule 1 halts every other
    step, as it sets off and halts again, stays committed, and one that rule 1
    has let drive for that long is free again, even among robots near it.
    """
    if result is not None and result.rule == RULE_HALT:
        return (1 if result.turn > 0.0 else -1), hold_steps
    if side and steps_left > 1:
        return side, steps_left - 1
    return 0, 0


def rear_blocked(ranges, angles, params: AvoidanceParams, range_min: float = 0.0,
                 range_max: float = math.inf, stopping_distance: float = 0.0,
                 speed_fraction: float = 0.0) -> bool:
    """
    Return True when a reversing robot must stop: something close behind it.

    ``ranges`` at ``angles`` are a scan looking backward (angle 0 straight
    behind).  The rule is rule 1 for the way back (:func:`halt_reach`) within
    +-``side_max_angle``.
    """
    if use_compiled():
        nearest = avoidance_kernels.halt_scan(
            ranges, angles, range_min, range_max, params.halt_distance, stopping_distance,
            params.clearance, speed_fraction, params.side_max_angle)[1]
        return nearest >= 0
    r = valid_ranges(ranges, range_min, range_max)
    a = np.asarray(angles, dtype=float)
    return bool(np.any(in_halt_reach(r, a, params, stopping_distance, speed_fraction)))


def _rules_turned(r: np.ndarray, a: np.ndarray, shift: Optional[float], view: tuple,
                  prefer: float, params: AvoidanceParams, compiled: bool):
    """Return :func:`_rules` in the frame of the turn ``shift`` (None: the beams' own)."""
    if compiled:
        return avoidance_kernels.rules(r, a, 0.0 if shift is None else shift,
                                       shift is not None, view, prefer, params)
    return _rules(r, a if shift is None else _wrap(a - shift), view, prefer, params)


def turns_other_way(r: np.ndarray, a: np.ndarray, view: tuple, goal_turn: float,
                    goal_error: Optional[float], params: AvoidanceParams,
                    compiled: Optional[bool] = None) -> bool:
    """
    Return True when the robot should turn away from ``goal_turn`` (``other_way``).

    That is when the option is on, the goal is more than 90 deg off the
    heading, and no rule fires in the frame of the opposite turn.
    ``compiled``: evaluate the rules compiled (default :func:`use_compiled`).
    """
    if not params.other_way or goal_error is None or abs(goal_error) <= math.pi / 2.0:
        return False
    other = -goal_turn
    if compiled is None:
        compiled = use_compiled()
    rule, _ = _rules_turned(r, a, other, (view[0] - other, view[1] - other), other, params,
                            compiled)
    return rule == RULE_NONE


def avoid(ranges, angles, goal_turn: float, params: AvoidanceParams,
          range_min: float = 0.0, range_max: float = math.inf,
          stopping_distance: float = 0.0, speed_fraction: float = 0.0,
          goal_error: Optional[float] = None, halt_side: int = 0,
          goal_distance: Optional[float] = None) -> AvoidanceResult:
    """
    Apply the avoidance rules to a scan; return the turn for this step.

    ``goal_turn`` is the heading change the behaviour wants (already limited
    to +-max_turn).  The rules are first checked in the frame of that intended
    heading; if none fires, the intended turn stands.  Otherwise, if the
    present heading is clear, it is held (the robot slides along what it would
    have steered into); if not, the rule that fires for the present heading
    turns the robot.

    ``stopping_distance`` (how far the robot still travels when it brakes now)
    widens the halt rule straight ahead: a reading at angle theta halts the
    robot within ``halt_distance + stopping_distance * cos(theta)``, and with a
    ``clearance`` earlier by that times ``speed_fraction`` (:func:`halt_reach`).
    With the robot at rest this is the paper's rule 1.

    ``goal_error`` is the whole heading error to the goal, before the turn
    limit.  With ``params.other_way`` (ours) a robot whose goal lies behind it
    (more than 90 deg off) and whose turn toward it is blocked while its
    heading is clear turns the other way round when that way is clear,
    instead of holding a heading that takes it ever farther from its goal
    (along a wall that the near way round would turn into, say).  With
    ``params.turn_guard`` (ours) rule 1 also guards the heading the robot
    turns to: a turn that would bring something within rule 1's reach ahead
    is not made (the robot holds its heading, and rules 2-4 see that), so a
    robot beside what it touches does not turn back into it.

    ``halt_side`` (+1 left, -1 right, 0 none) is the way rule 1 turned the
    robot last, for as long as the commitment lasts (the caller keeps it:
    :func:`halt_side_after`).  With ``params.commit_turn`` (ours) rule 1
    turns that way again instead of away from whatever is nearest now: a robot
    between two things within its reach, which the paper's rule turns from one
    toward the other and back for good, turns on until both are behind it
    (:func:`committed_turn`).  While committed, no turn the other way is made,
    the goal's or that of rules 2-4 (the robot holds its heading instead), so
    a robot freed from what it touches does not turn straight back into it.

    ``goal_distance`` is the distance from the robot's centre to its goal.
    With ``params.goal_bound`` (ours) rules 2-4 ignore readings beyond it:
    what lies farther than the goal cannot be on the way there, and a robot
    closing in on a group gathered beside an obstacle is otherwise turned away
    by the obstacle behind the point (rule 2 reaches ``front_distance``, 150 px
    in the paper's arenas, where the last robot to arrive is 30 px from it).
    Rule 1 sees every reading.
    """
    compiled = use_compiled()
    a = np.asarray(angles, dtype=float)
    if compiled:
        ranges = np.asarray(ranges, dtype=float)
        if ranges.shape != a.shape or a.ndim != 1:
            compiled = False            # the numpy path says what is wrong
    max_turn = params.max_turn
    committed = bool(params.commit_turn and halt_side)
    if compiled:
        r, i, a_max, a_min, view = avoidance_kernels.halt_scan(
            ranges, a, range_min, range_max, params.halt_distance, stopping_distance,
            params.clearance, speed_fraction, params.side_max_angle)
        if len(r) == 0:
            return AvoidanceResult(_limited(goal_turn, params), False, RULE_NONE)
        if i >= 0 and committed:
            return AvoidanceResult(_committed_turn(a_max, a_min, halt_side, params), True,
                                   RULE_HALT)
    else:
        r = valid_ranges(ranges, range_min, range_max)
        if r.shape != a.shape:
            raise ValueError(f'ranges and angles differ in shape: {r.shape} vs {a.shape}')
        if len(r) == 0:
            return AvoidanceResult(_limited(goal_turn, params), False, RULE_NONE)
        view = (float(a.min()), float(a.max()))
        touching = in_halt_reach(r, a, params, stopping_distance, speed_fraction)
        i = int(np.argmin(np.where(touching, r, np.inf))) if touching.any() else -1
        if i >= 0 and committed:
            return AvoidanceResult(committed_turn(a[touching], halt_side, params), True,
                                   RULE_HALT)
    if i >= 0:
        # Turn in place away from the nearest contact until it is behind.
        return AvoidanceResult(-max_turn if a[i] > 0.0 else max_turn, True, RULE_HALT)

    look = r
    if params.goal_bound and goal_distance is not None and goal_distance < math.inf:
        look = np.where(r > goal_distance, np.inf, r)
    if not params.turn_guard and not committed:
        return _steer(look, a, view, goal_turn, goal_error, params, compiled)

    def refused(turn):
        """Return True when ``turn`` turns back (committed) or into what rule 1 guards."""
        if committed and turn * halt_side < 0.0:
            return True
        return params.turn_guard and bool(np.any(in_halt_reach(
            r, _wrap(a - turn), params, stopping_distance, speed_fraction)))

    if goal_turn != 0.0 and refused(goal_turn):
        goal_turn = 0.0
    result = _steer(look, a, view, goal_turn, goal_error, params, compiled)
    if result.turn != 0.0 and refused(result.turn):
        return AvoidanceResult(0.0, False, result.rule)
    return result


def _steer(r: np.ndarray, a: np.ndarray, view: tuple, goal_turn: float,
           goal_error: Optional[float], params: AvoidanceParams,
           compiled: bool = False) -> AvoidanceResult:
    """Apply rules 2-4 to a scan in which rule 1 did not fire (see :func:`avoid`)."""
    rule, offset = _rules_turned(r, a, goal_turn, (view[0] - goal_turn, view[1] - goal_turn),
                                 goal_turn, params, compiled)
    if rule == RULE_NONE:
        return AvoidanceResult(_limited(goal_turn, params), False, RULE_NONE)
    if goal_turn != 0.0:
        now_rule, now_turn = _rules_turned(r, a, None, view, goal_turn, params, compiled)
        if now_rule == RULE_NONE:
            if turns_other_way(r, a, view, goal_turn, goal_error, params, compiled):
                return AvoidanceResult(_limited(-goal_turn, params), False, rule)
            return AvoidanceResult(0.0, False, rule)
        return AvoidanceResult(_limited(now_turn, params), False, now_rule)
    return AvoidanceResult(_limited(offset, params), False, rule)
