"""
The batch simulator vectorised over agents: every step is array operations.

:func:`simulate_vectorised` runs the same model, behaviours, delays and
avoidance as :func:`consensus_sim.batch.simulate` and returns the same
:class:`~consensus_sim.recording.RunResult`, judged by the same
:func:`~consensus_sim.outcome.evaluate_counts`.  It is meant to give the
same trajectories, bit for bit, not merely similar ones: every floating-point
expression of the per-agent path (``behaviours``, ``avoidance``, ``model``,
``bases``, ``world``) is rewritten with the same operands in the same order,
and the functions that numpy and :mod:`math` compute differently
(``atan2``, ``hypot``, ``asin``, and ``sin``/``cos`` in the model) are
evaluated with :mod:`math`, element by element, wherever the per-agent path
uses :mod:`math`.

Step k (1-based) runs at t = (k - 1) T, as in ``batch.simulate``:

1. *Broadcast.*  A ring buffer of H steps keeps every robot's position, the
   stamp t and, per directed link e = (i <- j) of the adjacency (stored as
   edge lists sorted by receiver, then sender: a CSR structure), whether the
   link was open (neither end inside a no-comm zone).  H covers the largest
   delay plus ``peer_timeout``, so a link that was last open before the ring
   starts could not be heard anyway.
2. *Delayed input.*  For every link the newest open sample with a stamp no
   newer than t - tau_e (+ ``STAMP_TOLERANCE``) is looked up newest-first in
   the ring: the zero-order hold of ``DelayedHistory.sample_at``, with the
   "heard within ``peer_timeout``" rule of ``Agent.heard`` on its stamp.  The
   consensus input is the masked product (A_heard @ P_delayed) / counts over
   the edge lists: each receiver's sum runs over its heard senders in id
   order with Python's own ``sum`` semantics (:func:`row_sums`), so it is
   exact to the bit, and costs O(edges), not O(n^2).  The own sample at
   t - tau_i comes from the same ring.
3. *Transitions.*  Each transition function of :mod:`consensus_agent.behaviours`
   has a vectorised twin (``TRANSITIONS_VEC``) that evaluates it for all
   agents with boolean masks; the chain of transitions within a step (up to
   ``len(Mode)``) and the entry actions (back-track count, turn target and
   side; the hybrid's retrace, history budget and stalled-seek count, and
   the back-tracks begun unheard that ``consensus.backtrack_growth`` counts,
   kept per agent as arrays) are applied to the agents that changed mode
   (``finish_brake`` included).
4. *Act.*  The speed profiles and turns of ``Agent._act`` per mode (with
   ``slow_turns``), the turn limit, the rear guard of a reversing robot
   where it has a rear scanner (``laser.rear``: the scalar
   :func:`~consensus_agent.avoidance.rear_blocked`, row by row), then the
   avoidance (:func:`avoid_many`, the four rules, the two frames and the
   speed-aware halt of :func:`consensus_agent.avoidance.avoid` with its
   thresholds and tie-breaks) for the agents that avoid this step (moving
   forward).  Lasers are cast only for those agents (and for turn
   sides chosen from the scan): scans are pure functions of the poses at
   the start of the step, so skipping unused ones changes nothing.
5. *Plant.*  ``limit_command``, the exact unicycle step of
   :mod:`consensus_agent.model` (closed form and small-omega series), the
   contact rule and contact counting of :class:`consensus_sim.bases.Bases`,
   by the same code (:func:`consensus_sim.contacts.resolve_step`,
   :class:`~consensus_sim.contacts.ContactLog`).

Scaling: above ``BRUTE_FORCE_ROBOTS`` robots the laser, the zone and
obstacle tests and the robot contacts are culled (:mod:`consensus_sim.culling`,
equal to the bit to the world's own functions).

Many arenas at once: :func:`simulate_many` steps several scenarios (a
study's arenas) as one array problem.  Their robots are rows of the same
arrays and their links one edge list, so the state machine, the consensus
sums, the speed profiles, the avoidance and the bases' step cost one set of
array operations per step for all of them; what belongs to an arena (its
zone test, its laser casts, its contact rule and contact log, its early
stop) runs arena by arena on that arena's rows.  No row's arithmetic
depends on another arena's, so each arena gives the run it gives alone, to
the bit.  An arena that stops leaves the batch: its rows are dropped from
every array, so a batch costs what its arenas still running cost.

Exactness, and what it rests on:

* the per-agent path's numpy expressions (the scan's directions, the
  corridor's ``np.sin``, the wraps) are repeated as numpy expressions, so
  they agree as long as numpy gives the same value for the same input
  whatever the array's shape (test_vectorised checks it wherever it runs);
* stamps are assumed to be more than ``STAMP_TOLERANCE`` apart (a period
  above 1 us): ``DelayedHistory`` would merge closer ones;
* ``Counters.path_length`` and ``avoidance_halts`` are not kept (no part of a
  RunResult), nor is the avoidance rule of each step (neither path records
  it);
* ``heard`` is int16, like the per-agent path's.
"""

import dataclasses
import math
import sys
from typing import Callable, Dict, List, Optional, Tuple

from consensus_agent import avoidance_kernels
from consensus_agent.avoidance import (rear_blocked, RULE_CORRIDOR, RULE_FRONT, RULE_HALT,
                                       RULE_NONE, RULE_SIDE, valid_ranges)
from consensus_agent.behaviours import (AgentParams, backtrack_cap, BEHAVIOURS,
                                        distance_to_stop, history_bound, HYBRID,
                                        MAX_GROWTH_STEPS, Mode, speed_toward_zero, stall_steps)
from consensus_agent.compiled import use_compiled
from consensus_agent.consensus import STAMP_TOLERANCE
from consensus_agent.laser import has_offset
from consensus_agent.scenario import AvoidanceParams, Scenario
from consensus_sim import kernels
from consensus_sim.batch import finish_run, settle_steps, settled_step
from consensus_sim.contacts import ContactLog, ContactSolver, resolve_step
from consensus_sim.culling import (BRUTE_FORCE_ROBOTS, CulledBlocked, CulledPolygons,
                                   grid_candidates, robot_contacts_fast, SubsetLaser,
                                   wrap_rel as _wrap_rel)
from consensus_sim.recording import RunResult
from consensus_sim.world import World
import numpy as np

#: Behaviours the vectorised path mirrors; others raise ValueError.
SUPPORTED_BEHAVIOURS = ('memoryless', 'peer', 'backtracking', 'history', 'history_backtrack')

#: Python's ``sum`` of floats is compensated (Neumaier) from 3.12 on.
COMPENSATED_SUM = sys.version_info >= (3, 12)

#: Rows of the free-sector search evaluated at once (memory: rows x sectors x beams).
SECTOR_CHUNK = 64

_PI = math.pi
_TWO_PI = 2.0 * math.pi


# --- exact scalar semantics on arrays ------------------------------------------

def pymin(a, b):
    """Return Python's ``min(a, b)`` elementwise (``a`` on ties, as Python does)."""
    return np.where(b < a, b, a)


def pymax(a, b):
    """Return Python's ``max(a, b)`` elementwise (``a`` on ties, as Python does)."""
    return np.where(b > a, b, a)


def pyclip(value, low, high):
    """Return :func:`consensus_agent.model.clip` elementwise."""
    return np.where(value < low, low, np.where(value > high, high, value))


def wrap_angles(angle: np.ndarray) -> np.ndarray:
    """Return :func:`consensus_agent.geometry.wrap_angle` elementwise."""
    wrapped = (angle + _PI) % _TWO_PI - _PI
    return np.where(wrapped < _PI, wrapped, -_PI)


def math_map(func: Callable[[float], float], x: np.ndarray) -> np.ndarray:
    """Return ``func`` (a :mod:`math` function) applied to each element of 1-D ``x``."""
    return np.fromiter(map(func, x.tolist()), dtype=float, count=len(x))


def math_map2(func: Callable[[float, float], float], x: np.ndarray,
              y: np.ndarray) -> np.ndarray:
    """Return ``func(x_i, y_i)`` (a :mod:`math` function) for 1-D ``x`` and ``y``."""
    return np.fromiter(map(func, x.tolist(), y.tolist()), dtype=float, count=len(x))


def speed_toward_zero_vec(v: np.ndarray, decel: float, period: float) -> np.ndarray:
    """Return :func:`consensus_agent.behaviours.speed_toward_zero` elementwise."""
    dv = decel * period
    return np.where(v > 0.0, pymax(v - dv, 0.0), np.where(v < 0.0, pymin(v + dv, 0.0), 0.0))


def speed_up_vec(v: np.ndarray, target, accel: float, decel: float,
                 period: float) -> np.ndarray:
    """Return :func:`consensus_agent.behaviours.speed_up` elementwise."""
    return np.where(v < target, pymin(v + accel * period, target),
                    np.where(v > target, pymax(v - decel * period, target), v))


def row_sums(values: np.ndarray, rows: np.ndarray, mask: np.ndarray, by_slot,
             n: int) -> np.ndarray:
    """
    Return per-row sums of ``values[e]`` (E, d) over the edges e with ``mask[e]``.

    Each row is summed in edge order with the semantics of Python's ``sum`` of
    floats, so that the result equals ``consensus_input``'s to the bit: left
    to right from 0.0 (``np.bincount`` with weights, which accumulates in input
    order), or, where Python compensates its sums (3.12+, Neumaier), the same
    compensation one CSR slot at a time (``by_slot[s]``: the edges that are
    the s-th of their row, so rows are unique within a slot).
    """
    if not COMPENSATED_SUM:
        r = rows[mask]
        return np.column_stack([np.bincount(r, weights=values[mask, d], minlength=n)
                                for d in range(values.shape[1])])
    acc = np.zeros((n,) + values.shape[1:])
    comp = np.zeros_like(acc)
    for edges in by_slot:
        e = edges[mask[edges]]
        if not len(e):
            continue
        r, x = rows[e], values[e]
        f = acc[r]
        t = f + x
        comp[r] += np.where(np.abs(f) >= np.abs(x), (f - t) + x, (x - t) + f)
        acc[r] = t
    fix = (comp != 0.0) & np.isfinite(comp)
    return np.where(fix, acc + comp, acc)


def hold_slots(ring_open: np.ndarray, ring_stamp: np.ndarray, limit: np.ndarray, k: int,
               compiled: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (found, slot) per link: its newest open sample stamped at most ``limit``.

    The ring holds ``len(ring_stamp)`` steps; step ``k``'s samples are in slot
    ``(k - 1) % ring``, and the search goes back from there over the steps
    written (``DelayedHistory.sample_at``'s zero-order hold, link by link);
    ``ring_open`` (ring, E) says whether each link's sample of a step got
    through.  ``compiled``: :func:`consensus_sim.kernels.hold_slots`, the same
    search link by link.
    """
    if compiled:
        return kernels.hold_slots(ring_open, ring_stamp, limit, k)
    ring = len(ring_stamp)
    found = np.zeros(ring_open.shape[1], dtype=bool)
    found_slot = np.zeros(ring_open.shape[1], dtype=np.int64)
    for lag in range(min(k, ring)):
        s = (k - 1 - lag) % ring
        take = ~found & ring_open[s] & (ring_stamp[s] <= limit)
        found_slot[take] = s
        found |= take
        if found.all():
            break
    return found, found_slot


# --- transitions, vectorised ---------------------------------------------------------

class SituationVec:
    """The fields of :class:`consensus_agent.behaviours.Situation`, as arrays."""

    def __init__(self, behaviour: str, step: int, step_min: int, connected: np.ndarray,
                 r: np.ndarray, ccr: float, stopped: np.ndarray, mode_steps: np.ndarray,
                 b1: int, b2: int, backtrack_max_steps, has_memory: np.ndarray,
                 turn_done: np.ndarray, finish_brake: bool = False,
                 history_timeout_steps=50, stall_steps: int = 100, seek_idle_steps=0,
                 stall_radius: float = 90.0, gathered=True):
        """
        Hold one step's situation of every agent.

        ``backtrack_max_steps`` and the hybrid's ``history_timeout_steps``,
        ``seek_idle_steps`` and ``gathered`` are arrays, one entry per agent, or
        one value for all.
        """
        self.behaviour = behaviour
        self.step = step
        self.step_min = step_min
        self.connected = connected
        self.r = r
        self.ccr = ccr
        self.stopped = stopped
        self.mode_steps = mode_steps
        self.b1 = b1
        self.b2 = b2
        self.backtrack_max_steps = backtrack_max_steps
        self.has_memory = has_memory
        self.turn_done = turn_done
        self.finish_brake = finish_brake
        self.history_timeout_steps = history_timeout_steps
        self.stall_steps = stall_steps
        self.seek_idle_steps = seek_idle_steps
        self.stall_radius = stall_radius
        self.gathered = gathered


def _full(s: SituationVec, mode: Mode) -> np.ndarray:
    return np.full(len(s.connected), int(mode), dtype=np.int64)


def lost_mode_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.lost_mode`."""
    if s.behaviour == 'backtracking':
        return _full(s, Mode.BACKTRACK_BRAKE)
    if s.behaviour == HYBRID:
        return hybrid_lost_mode_vec(s)
    if s.behaviour == 'history':
        return np.where(s.has_memory, int(Mode.HISTORY), int(Mode.WAIT))
    return _full(s, Mode.WAIT)


def from_startup_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_startup`."""
    return _full(s, Mode.SEEK if s.step > s.step_min else Mode.STARTUP)


def from_seek_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_seek`."""
    seek = np.where(s.r <= s.ccr, int(Mode.BRAKE), int(Mode.SEEK))
    if s.behaviour == HYBRID:
        seek = np.where(seek_stalled_vec(s), int(Mode.BACKTRACK_BRAKE), seek)
    return np.where(~s.connected, lost_mode_vec(s), seek)


def from_brake_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_brake`."""
    seek = (s.r > s.ccr) & (s.stopped | (not s.finish_brake))
    return np.where(~s.connected, lost_mode_vec(s),
                    np.where(seek, int(Mode.SEEK),
                             np.where(s.stopped, int(Mode.HALTED), int(Mode.BRAKE))))


def from_halted_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_halted`."""
    return np.where(~s.connected, lost_mode_vec(s),
                    np.where(s.r > s.ccr, int(Mode.SEEK), int(Mode.HALTED)))


def from_wait_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_wait`."""
    if s.behaviour == HYBRID:
        return leave_hold_hybrid_vec(s)
    return np.where(s.connected, int(Mode.SEEK), int(Mode.WAIT))


def from_backtrack_brake_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_backtrack_brake`."""
    return np.where(s.stopped, int(Mode.BACKTRACK), int(Mode.BACKTRACK_BRAKE))


def from_backtrack_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_backtrack`."""
    done = ((s.mode_steps >= s.b1) & s.connected) | (s.mode_steps >= s.backtrack_max_steps)
    return np.where(done, int(Mode.BACKTRACK_STOP), int(Mode.BACKTRACK))


def from_backtrack_stop_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_backtrack_stop`."""
    return np.where(s.stopped, int(Mode.TURN), int(Mode.BACKTRACK_STOP))


def from_turn_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_turn`."""
    return np.where(s.turn_done, int(Mode.DETOUR), int(Mode.TURN))


def from_detour_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_detour`."""
    return np.where(~s.connected, int(Mode.BACKTRACK_BRAKE),
                    np.where(s.r <= s.ccr, int(Mode.BRAKE),
                             np.where(s.mode_steps >= s.b2, int(Mode.SEEK),
                                      int(Mode.DETOUR))))


def from_history_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_history`."""
    if s.behaviour == HYBRID:
        exhausted = ~s.connected & ((s.r <= s.ccr) | (s.mode_steps >= s.history_timeout_steps))
        return np.where(s.connected, int(Mode.SEEK),
                        np.where(exhausted, int(Mode.BACKTRACK_BRAKE), int(Mode.HISTORY)))
    return np.where(s.connected, int(Mode.SEEK),
                    np.where(s.r <= s.ccr, int(Mode.HISTORY_HALTED), int(Mode.HISTORY)))


def from_history_halted_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.from_history_halted`."""
    if s.behaviour == HYBRID:
        return leave_hold_hybrid_vec(s)
    return np.where(s.connected, int(Mode.SEEK),
                    np.where(s.r > s.ccr, int(Mode.HISTORY), int(Mode.HISTORY_HALTED)))


def hybrid_lost_mode_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.hybrid_lost_mode`."""
    return np.where(s.has_memory, int(Mode.HISTORY), int(Mode.BACKTRACK_BRAKE))


def seek_stalled_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.seek_stalled`."""
    return s.connected & s.gathered & (s.ccr < s.r) & (s.r <= s.stall_radius) & \
        (s.seek_idle_steps >= s.stall_steps)


def leave_hold_hybrid_vec(s: SituationVec) -> np.ndarray:
    """Vectorise :func:`consensus_agent.behaviours.leave_hold_hybrid`."""
    return np.where(s.connected, int(Mode.SEEK), hybrid_lost_mode_vec(s))


TRANSITIONS_VEC: Dict[Mode, Callable[[SituationVec], np.ndarray]] = {
    Mode.STARTUP: from_startup_vec, Mode.SEEK: from_seek_vec, Mode.BRAKE: from_brake_vec,
    Mode.HALTED: from_halted_vec, Mode.WAIT: from_wait_vec,
    Mode.BACKTRACK_BRAKE: from_backtrack_brake_vec, Mode.BACKTRACK: from_backtrack_vec,
    Mode.BACKTRACK_STOP: from_backtrack_stop_vec, Mode.TURN: from_turn_vec,
    Mode.DETOUR: from_detour_vec, Mode.HISTORY: from_history_vec,
    Mode.HISTORY_HALTED: from_history_halted_vec,
}


def next_modes(modes: np.ndarray, s: SituationVec) -> np.ndarray:
    """Return the mode that follows each agent's mode (vectorised ``next_mode``)."""
    out = modes.astype(np.int64, copy=True)
    present = np.bincount(modes, minlength=len(Mode))
    for m in np.nonzero(present)[0]:
        rows = modes == m
        out[rows] = TRANSITIONS_VEC[Mode(int(m))](s)[rows]
    return out


# --- avoidance, vectorised --------------------------------------------------------------

def free_sector_offsets(r: np.ndarray, rel: np.ndarray, low: np.ndarray, high: np.ndarray,
                        prefer: np.ndarray, params: AvoidanceParams) -> np.ndarray:
    """
    Vectorise :func:`consensus_agent.avoidance.free_sector_offset` over rows.

    ``r`` and ``rel`` are (m, b), ``low``, ``high`` and ``prefer`` (m,).  The
    sector centres, their order (the preferred side first), the view filter,
    the first free sector and the farthest-reading fallback are those of the
    scalar function.
    """
    width = params.sector_width
    count = int(math.floor(math.pi / 2.0 / width))
    m = np.arange(1, count + 1, dtype=float)
    plus = (np.column_stack([1.0 * m, -1.0 * m]) * width).ravel()
    minus = (np.column_stack([-1.0 * m, 1.0 * m]) * width).ravel()
    centres = np.where((prefer >= 0.0)[:, None], plus[None, :], minus[None, :])   # (m, C)
    valid = (centres - width / 2 >= low[:, None]) & (centres + width / 2 <= high[:, None])
    out = np.zeros(len(r))
    for start in range(0, len(r), SECTOR_CHUNK):
        sl = slice(start, start + SECTOR_CHUNK)
        member = np.abs(rel[sl, None, :] - centres[sl, :, None]) <= width / 2.0 + 1e-9
        nearest = np.where(member, r[sl, None, :], np.inf).min(axis=2)
        ok = valid[sl]
        free = (nearest > params.front_distance) & ok
        pick = np.where(free.any(axis=1), np.argmax(free, axis=1),
                        np.argmax(np.where(ok, nearest, -np.inf), axis=1))
        chosen = centres[sl][np.arange(len(pick)), pick]
        out[sl] = np.where(ok.any(axis=1), chosen, 0.0)
    return out


def rules_many(r: np.ndarray, rel: np.ndarray, low: np.ndarray, high: np.ndarray,
               prefer: np.ndarray, params: AvoidanceParams) -> Tuple[np.ndarray, np.ndarray]:
    """
    Vectorise ``consensus_agent.avoidance._rules`` (rules 2-4 in one frame).

    Return (rule, turn relative to that frame) per row.
    """
    absrel = np.abs(rel)
    front = absrel <= params.front_half_angle + 1e-9
    front_fire = np.any(front & (r <= params.front_distance), axis=1)

    corridor = (absrel >= params.corridor_min_angle - 1e-9) & \
        (absrel <= params.corridor_max_angle + 1e-9)
    width = params.corridor_half_width
    with np.errstate(invalid='ignore'):
        hits = corridor & (r * np.sin(absrel) < width)
    corridor_fire = np.any(hits, axis=1) & ~front_fire

    side = (absrel >= params.side_min_angle - 1e-9) & \
        (absrel <= params.side_max_angle + 1e-9) & (r <= params.side_distance)
    side_fire = np.any(side, axis=1) & ~front_fire & ~corridor_fire

    rule = np.full(len(r), RULE_NONE, dtype=np.int64)
    turn = np.zeros(len(r))
    if front_fire.any():
        f = np.nonzero(front_fire)[0]
        rule[f] = RULE_FRONT
        turn[f] = free_sector_offsets(r[f], rel[f], low[f], high[f], prefer[f], params)
    if corridor_fire.any():
        c = np.nonzero(corridor_fire)[0]
        i = np.argmin(np.where(hits[c], r[c], np.inf), axis=1)
        r_i, absrel_i, rel_i = r[c, i], absrel[c, i], rel[c, i]
        clear_angle = math_map(math.asin, pymin(1.0, width / r_i))
        needed = clear_angle - absrel_i + params.min_turn
        needed = pymax(params.min_turn, pymin(params.max_turn, needed))
        rule[c] = RULE_CORRIDOR
        turn[c] = np.where(rel_i > 0.0, -needed, needed)
    if side_fire.any():
        s = np.nonzero(side_fire)[0]
        i = np.argmin(np.where(side[s], r[s], np.inf), axis=1)
        rule[s] = RULE_SIDE
        turn[s] = np.where(rel[s, i] > 0.0, -params.max_turn, params.max_turn)
    return rule, turn


def avoid_many(ranges: np.ndarray, angles: np.ndarray, goal_turn: np.ndarray,
               params: AvoidanceParams, range_min: float = 0.0, range_max: float = math.inf,
               stopping_distance: Optional[np.ndarray] = None,
               speed_fraction: Optional[np.ndarray] = None, compiled: Optional[bool] = None,
               goal_distance: Optional[np.ndarray] = None):
    """
    Vectorise :func:`consensus_agent.avoidance.avoid` over rows of scans.

    ``ranges`` is (m, b), ``angles`` (b,), ``goal_turn`` and
    ``stopping_distance`` (m,).  Return (turn, halt, rule) arrays of (m,).
    ``goal_distance`` (m,), with ``params.goal_bound``: rules 2-4 ignore
    readings beyond it (inf: none ignored).
    ``compiled`` (default :func:`consensus_agent.compiled.use_compiled`):
    one compiled loop over the rows
    (:func:`consensus_agent.avoidance_kernels.avoid_rows`, the same answers).
    """
    m = len(ranges)
    if stopping_distance is None:
        stopping_distance = np.zeros(m)
    a = np.asarray(angles, dtype=float)
    max_turn = params.max_turn

    def limited(turn):
        return pymax(-max_turn, pymin(max_turn, turn))

    turn = np.zeros(m)
    halt = np.zeros(m, dtype=bool)
    rule = np.full(m, RULE_NONE, dtype=np.int64)
    if m == 0:
        return turn, halt, rule
    if len(a) == 0:
        return limited(goal_turn), halt, rule
    bounded = params.goal_bound and goal_distance is not None
    if use_compiled() if compiled is None else compiled:
        return avoidance_kernels.avoid_rows(
            ranges, a, goal_turn, params, range_min, range_max, stopping_distance,
            np.zeros(m) if speed_fraction is None else speed_fraction,
            np.asarray(goal_distance, dtype=float) if bounded else np.full(m, np.inf))
    r = valid_ranges(ranges, range_min, range_max)
    view = (float(a.min()), float(a.max()))

    ahead = np.abs(a) <= params.side_max_angle + 1e-9
    reach = params.halt_distance + pymax(stopping_distance, 0.0)[:, None] * \
        np.maximum(np.cos(a), 0.0)[None, :]
    if params.clearance:
        reach = reach + params.clearance * speed_fraction[:, None]
    touching = ahead[None, :] & (r <= reach)
    halting = touching.any(axis=1)
    if halting.any():
        h = np.nonzero(halting)[0]
        i = np.argmin(np.where(touching[h], r[h], np.inf), axis=1)
        turn[h] = np.where(a[i] > 0.0, -max_turn, max_turn)
        halt[h] = True
        rule[h] = RULE_HALT
    go = np.nonzero(~halting)[0]
    if not len(go):
        return turn, halt, rule
    g = goal_turn[go]
    rg = r[go]
    if bounded:             # avoidance.goal_bound: rules 2-4 do not look beyond the goal
        rg = np.where(rg > np.asarray(goal_distance, dtype=float)[go, None], np.inf, rg)
    rel = _wrap_rel(a[None, :] - g[:, None])
    rule1, offset = rules_many(rg, rel, view[0] - g, view[1] - g, g, params)
    none = rule1 == RULE_NONE
    turn_go = np.where(none, limited(g), limited(offset))
    rule_go = rule1.copy()
    again = np.nonzero(~none & (g != 0.0))[0]
    if len(again):
        lows = np.full(len(again), view[0])
        highs = np.full(len(again), view[1])
        now_rule, now_turn = rules_many(rg[again], np.broadcast_to(a, (len(again), len(a))),
                                        lows, highs, g[again], params)
        clear = now_rule == RULE_NONE
        turn_go[again] = np.where(clear, 0.0, limited(now_turn))
        rule_go[again] = np.where(clear, rule1[again], now_rule)
    turn[go] = turn_go
    rule[go] = rule_go
    return turn, halt, rule


# --- the plant --------------------------------------------------------------------------------

def limit_commands(v: np.ndarray, v_cmd: np.ndarray, omega_cmd: np.ndarray, limits,
                   period: float) -> Tuple[np.ndarray, np.ndarray]:
    """Vectorise :func:`consensus_agent.model.limit_command`."""
    bad = ~(np.isfinite(v_cmd) & np.isfinite(omega_cmd))
    v_cmd = np.where(bad, 0.0, v_cmd)
    omega_cmd = np.where(bad, 0.0, omega_cmd)
    dv_max = max(limits.accel, limits.decel) * period
    v_new = pyclip(v_cmd, v - dv_max, v + dv_max)
    v_new = pyclip(v_new, limits.v_min, limits.v_max)
    omega_new = pyclip(omega_cmd, -limits.omega_max, limits.omega_max)
    return v_new, omega_new


def unicycle_steps(states: np.ndarray, v_next: np.ndarray, omega_next: np.ndarray,
                   period: float) -> np.ndarray:
    """
    Vectorise :func:`consensus_agent.model.step` over (n, 5) ``states``.

    Same closed form, same small-omega series, the same order of every
    operation, and :mod:`math`'s sin and cos.  Robots with v = v_next = 0
    and omega = 0 (and a position off both axes) do not move: their
    displacement is a signed zero, which leaves x and y unchanged.
    """
    x, y, phi0, v0 = states[:, 0], states[:, 1], states[:, 2], states[:, 3]
    omega = omega_next
    s = period
    u1 = (v_next - v0) / period
    dx = np.zeros(len(x))
    dy = np.zeros(len(x))
    still = (v0 == 0.0) & (v_next == 0.0) & (omega == 0.0) & (x != 0.0) & (y != 0.0)
    series = (np.abs(omega * s) < 1e-3) & ~still
    closed = ~(np.abs(omega * s) < 1e-3) & ~still
    if series.any():
        k = np.nonzero(series)[0]
        v, u, w, p = v0[k], u1[k], omega[k], phi0[k]
        m0 = v * s + u * s * s / 2.0
        m1 = v * s * s / 2.0 + u * s ** 3 / 3.0
        m2 = v * s ** 3 / 3.0 + u * s ** 4 / 4.0
        c, sn = math_map(math.cos, p), math_map(math.sin, p)
        w2 = w * w / 2.0
        dx[k] = c * m0 - w * sn * m1 - w2 * c * m2
        dy[k] = sn * m0 + w * c * m1 - w2 * sn * m2
    if closed.any():
        k = np.nonzero(closed)[0]
        v, u, w, p = v0[k], u1[k], omega[k], phi0[k]
        phi1 = p + w * s
        v1 = v + u * s
        inv_w, inv_w2 = 1.0 / w, 1.0 / (w * w)
        mid = p + 0.5 * w * s
        sin_half = math_map(math.sin, 0.5 * w * s)
        sin1, sin0 = math_map(math.sin, phi1), math_map(math.sin, p)
        cos1, cos0 = math_map(math.cos, phi1), math_map(math.cos, p)
        sin_mid, cos_mid = math_map(math.sin, mid), math_map(math.cos, mid)
        dx[k] = (v1 * sin1 - v * sin0) * inv_w - 2.0 * u * sin_mid * sin_half * inv_w2
        dy[k] = (-v1 * cos1 + v * cos0) * inv_w + 2.0 * u * cos_mid * sin_half * inv_w2
    out = np.empty_like(states)
    out[:, 0] = x + dx
    out[:, 1] = y + dy
    out[:, 2] = wrap_angles(phi0 + omega_next * period)
    out[:, 3] = v_next
    out[:, 4] = omega_next
    return out


# --- the simulator ----------------------------------------------------------------------------

class _Links:
    """The adjacency as edge lists (CSR: by receiver, then sender) with their delays."""

    def __init__(self, n: int, rows: np.ndarray, cols: np.ndarray, delay: np.ndarray):
        """Keep the links (rows, cols sorted by receiver, then sender) of ``n`` robots."""
        self.n, self.rows, self.cols, self.delay = n, rows, cols, delay
        counts = np.bincount(self.rows, minlength=self.n)
        indptr = np.concatenate([[0], np.cumsum(counts)])
        slot = np.arange(len(self.rows)) - indptr[self.rows]
        self.max_degree = int(counts.max()) if len(counts) else 0
        self.by_slot = [np.nonzero(slot == s)[0] for s in range(self.max_degree)]

    @classmethod
    def of(cls, scenario: Scenario) -> '_Links':
        """Return the links of ``scenario``'s adjacency and delays."""
        a = np.asarray(scenario.adjacency, dtype=bool)
        rows, cols = np.nonzero(a)                  # row-major: sorted (i, j)
        return cls(len(a), rows, cols,
                   np.asarray(scenario.link_delay_s, dtype=float)[rows, cols])


def unmirrored_options(scenario: Scenario) -> List[str]:
    """Return the options of ``scenario`` that this path does not mirror (empty: none)."""
    return [name for name, on in (
        ('a laser mounted off the robot centre (laser.mount)', has_offset(scenario.laser.mount)),
        ('neighbours as obstacles (avoidance.neighbours)', scenario.avoidance.neighbours),
        ('turning the other way round (avoidance.other_way)', scenario.avoidance.other_way),
        ('rule 1 guarding the turn (avoidance.turn_guard)', scenario.avoidance.turn_guard),
        ('rule 1 committed to its turn (avoidance.commit_turn)', scenario.avoidance.commit_turn),
        ('robots without a laser (robots.laser)', not all(r.laser for r in scenario.robots)))
        if on]


def mirrors(scenario: Scenario, behaviour: Optional[str] = None) -> bool:
    """Return True when this path runs ``scenario`` with ``behaviour`` (its results exactly)."""
    behaviour = behaviour or scenario.behaviour
    return behaviour in SUPPORTED_BEHAVIOURS and not unmirrored_options(scenario)


def _check_behaviour(behaviour: str) -> None:
    if behaviour not in BEHAVIOURS:
        raise ValueError(f'unknown behaviour {behaviour!r}; expected one of '
                         f'{", ".join(BEHAVIOURS)}')
    if behaviour not in SUPPORTED_BEHAVIOURS:
        raise ValueError(f'behaviour {behaviour!r} has no vectorised mirror yet; the '
                         f'vectorised path runs {", ".join(SUPPORTED_BEHAVIOURS)} '
                         f'(use consensus_sim.batch.simulate)')


def batch_signature(scenario: Scenario) -> str:
    """
    Return what every scenario stepped in one :func:`simulate_many` batch shares.

    The agents' parameters (of robot 0, which the path applies to every robot),
    the bases' limits, the period, the contact rule and the laser; the arenas
    (walls, obstacles, zones, robots, links, delays) may differ.  A text (the
    fields' reprs, exact for floats), so that runs can be grouped by it.
    Robot 0's own link delays are left out: the path takes every link's delay
    from the scenario's table.
    """
    params = dataclasses.replace(AgentParams.from_scenario(scenario, 0), link_delays={})
    return repr((params, scenario.motion, scenario.step_s, scenario.arena.contacts,
                 scenario.laser))


def simulate_vectorised(scenario: Scenario, behaviour: Optional[str] = None,
                        steps: Optional[int] = None, early_stop: bool = True,
                        lasers: bool = True, seed: Optional[int] = None) -> RunResult:
    """Run ``scenario`` with ``behaviour``, every agent as arrays (see the module docstring)."""
    return simulate_many([scenario], behaviour or scenario.behaviour, steps=steps,
                         early_stop=early_stop, lasers=lasers,
                         seeds=None if seed is None else [seed])[0]


class _Arena:
    """One scenario of a batch: its geometry, its rows among the active ones, its records."""

    def __init__(self, index: int, scenario: Scenario, steps: int, seed: int, first: int,
                 compiled: bool):
        self.index = index
        self.scenario = scenario
        self.n = scenario.n
        self.steps = steps
        self.seed = seed
        self.world = World(scenario)
        self.laser = SubsetLaser(self.world)
        # Compiled, the zone test of every robot against every edge beats the cull.
        self.zones = self.world.zone_set if self.n <= BRUTE_FORCE_ROBOTS or compiled else \
            CulledPolygons(scenario.zones)
        self.blocked = CulledBlocked(self.world)
        self.solver = ContactSolver(self.world)
        self.contacts = ContactLog(self.n)
        self.links = _Links.of(scenario)
        self.settle = settle_steps(scenario)
        self.quiet = 0
        self.rows = np.arange(first, first + self.n)    # its rows in the records
        self.start = first                                # its first active row

    @property
    def active(self) -> slice:
        """Return the slice of its rows among the active rows."""
        return slice(self.start, self.start + self.n)

    def robot_contacts(self, positions: np.ndarray):
        """Return the overlapping robot pairs at ``positions`` (the pass-through rule's)."""
        return robot_contacts_fast(self.world, positions)


class _JointLaser:
    """
    The compiled casts of several arenas in one kernel call.

    The arenas' edge tables are joined (:func:`consensus_sim.kernels.joined_scan_edges`)
    and each scan is given its own arena's groups, edges and robots, so a
    scan meets what it meets when its arena casts alone: the same kernel, on
    the same numbers, in the same order.  Usable when every arena's laser is
    compiled with the same settings (none culled, or all culled alike).
    """

    def __init__(self, arenas: List[_Arena]):
        lasers = [a.laser for a in arenas]
        self.usable = all(laser.compiled for laser in lasers)
        if not self.usable:
            return
        settings = [laser._settings(a.n) for laser, a in zip(lasers, arenas)]
        self.usable = all(np.array_equal(x, settings[0]) for x in settings)
        if not self.usable:
            return
        self.settings = settings[0]
        self.edges, spans = kernels.joined_scan_edges([laser._edges for laser in lasers])
        self.spans = {a.index: spans[k] for k, a in enumerate(arenas)}
        self.laser = lasers[0]          # its scanners and beams: every arena's are the same
        self.layout(arenas)

    def layout(self, live: List[_Arena]) -> None:
        """Set each active row's span: its arena's groups, edges and robots."""
        if self.usable:
            self.row_spans = np.concatenate([
                np.tile(np.concatenate([self.spans[a.index], [a.start, a.start + a.n]]),
                        (a.n, 1)) for a in live]).astype(np.int64)

    def cast(self, idx: np.ndarray, pos: np.ndarray, phi: np.ndarray,
             rear: bool) -> np.ndarray:
        """Return the scans of active rows ``idx`` of the arenas laid out last."""
        scanners, centres = self.laser._kernel_inputs(pos, phi, rear)
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        cos_b, sin_b = kernels.beam_directions(scanners[idx, 2], self.laser.angles)
        return kernels.cast_scan(scanners, idx, cos_b, sin_b, self.edges,
                                 centres, self.settings, np.ascontiguousarray(self.row_spans[idx]))


class _ContactScreen:
    """
    Which arenas of a batch may meet a contact this step: the others skip the solver.

    The solid rule's broad phase (:meth:`consensus_sim.contacts.ContactSolver._robot_pairs`
    and ``_static_pairs``: a robot pair or a robot and a wall or obstacle edge
    close enough to touch within the step, one of them moving), for the robot
    pairs and edges of every arena of up to ``BRUTE_FORCE_ROBOTS`` robots at
    once, with the bounds widened by a relative 1e-9: an arena it clears has
    no candidate pair, so its solver would return the proposed states and no
    contact; any other arena (and every larger one) goes through the solver.
    """

    def __init__(self, live: List[_Arena]):
        pairs, edges, self.always = [], [], []
        for a, arena in enumerate(live):
            if arena.n > BRUTE_FORCE_ROBOTS:
                self.always.append(a)
                continue
            i, j = np.triu_indices(arena.n, k=1)
            pairs.append((i + arena.start, j + arena.start, np.full(len(i), a)))
            segments = arena.solver.segments
            rows = np.repeat(np.arange(arena.n), len(segments)) + arena.start
            edges.append((rows, np.tile(segments, (arena.n, 1)), np.full(len(rows), a)))
        self.count = len(live)
        self.radius = live[0].solver.radius
        self.touch = live[0].solver.touch
        join = (lambda parts, k: np.concatenate([part[k] for part in parts])
                if parts else np.zeros(0, dtype=np.int64))
        self.i, self.j, self.pair_arena = (join(pairs, k) for k in range(3))
        self.row, self.edge_arena = join(edges, 0), join(edges, 2)
        seg = np.concatenate([e[1] for e in edges]) if edges else np.zeros((0, 4))
        self.x0, self.y0 = seg[:, 0], seg[:, 1]
        self.dx, self.dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        self.length2 = self.dx * self.dx + self.dy * self.dy

    def flagged(self, state: np.ndarray, v_next: np.ndarray, period: float) -> np.ndarray:
        """Return, per live arena, whether its solver must run (states at the step's start)."""
        out = np.zeros(self.count, dtype=bool)
        out[self.always] = True
        x, y = state[:, 0], state[:, 1]
        reach = period * np.maximum(np.abs(state[:, 3]), np.abs(v_next))
        wide = 1.0 + 1e-9
        if len(self.i):
            i, j = self.i, self.j
            d = np.hypot(x[i] - x[j], y[i] - y[j])
            near = (d <= (2.0 * self.radius + reach[i] + reach[j] + self.touch) * wide + 1e-9) \
                & ((reach[i] > 0.0) | (reach[j] > 0.0))
            out[self.pair_arena[near]] = True
        if len(self.row):
            r = self.row
            moving = reach[r] > 0.0
            t = np.clip(((x[r] - self.x0) * self.dx + (y[r] - self.y0) * self.dy)
                        / self.length2, 0.0, 1.0)
            dist = np.hypot(self.x0 + t * self.dx - x[r], self.y0 + t * self.dy - y[r])
            near = moving & (dist <= (self.radius + reach[r] + self.touch) * wide + 1e-9)
            out[self.edge_arena[near]] = True
        return out


def _joined_links(arenas: List[_Arena]) -> _Links:
    """Return the edge lists of the arenas' links, in the active rows' numbering."""
    return _Links(sum(a.n for a in arenas),
                  np.concatenate([a.links.rows + a.start for a in arenas]).astype(np.int64),
                  np.concatenate([a.links.cols + a.start for a in arenas]).astype(np.int64),
                  np.concatenate([a.links.delay for a in arenas]))


def simulate_many(scenarios: List[Scenario], behaviour: str, steps: Optional[int] = None,
                  early_stop: bool = True, lasers: bool = True,
                  seeds: Optional[List[int]] = None) -> List[RunResult]:
    """
    Run every scenario of ``scenarios`` with ``behaviour``, all as one array problem.

    The arenas step together, each on its own geometry (walls, obstacles,
    zones, laser, contact rule) and links, and each gives the
    :class:`RunResult` that :func:`simulate_vectorised` gives it alone: the
    agents' rows are independent of one another outside the arena's own
    sums, casts and contacts, so one batch costs one step's array work for
    all of them.  An arena that stops early (or reaches its ``steps``) leaves
    the batch.  The scenarios must share :func:`batch_signature`.
    """
    scenarios = list(scenarios)
    if not scenarios:
        return []
    _check_behaviour(behaviour)
    for scenario in scenarios:
        missing = unmirrored_options(scenario)
        if missing:
            raise ValueError('%s: no vectorised mirror yet (use consensus_sim.batch.simulate)'
                             % '; '.join(missing))
    signature = batch_signature(scenarios[0])
    for scenario in scenarios[1:]:
        if batch_signature(scenario) != signature:
            raise ValueError(f'{scenario.name}: its agents, bases, period, contact rule or '
                             f"laser differ from {scenarios[0].name}'s; a batch shares them")
    seeds = [sc.seed for sc in scenarios] if seeds is None else [int(x) for x in seeds]
    if len(seeds) != len(scenarios):
        raise ValueError(f'expected one seed per scenario ({len(scenarios)}), got {len(seeds)}')
    limits = [sc.consensus.step_max if steps is None else int(steps) for sc in scenarios]
    for count in limits:
        if count < 1:
            raise ValueError(f'steps must be >= 1, got {count}')
    first = scenarios[0]
    period = first.step_s
    p = AgentParams.from_scenario(first, 0)
    lim, av = p.limits, p.avoidance
    compiled = use_compiled()
    arenas, total = [], 0
    for index, (scenario, count, seed) in enumerate(zip(scenarios, limits, seeds)):
        arenas.append(_Arena(index, scenario, count, seed, total, compiled))
        total += scenario.n
    angles = arenas[0].world.angles
    for arena in arenas[1:]:
        if not np.array_equal(arena.world.angles, angles):
            raise ValueError(f'{arena.scenario.name}: its beams differ from '
                             f"{first.name}'s; a batch shares them")
    links = _joined_links(arenas)
    rows, cols = links.rows, links.cols
    n = total
    longest = max(limits)
    results: List[Optional[RunResult]] = [None] * len(arenas)

    # Ring buffer: enough steps that an older sample fails the timeout anyway.
    oldest = max([p.processing_delay, *links.delay.tolist()]) + p.peer_timeout
    ring = int(math.ceil(oldest / period)) + 3
    ring_pos = np.zeros((ring, n, 2))
    ring_open = np.zeros((ring, len(rows)), dtype=bool)
    ring_stamp = np.zeros(ring)

    state = np.array([(r.x, r.y, r.heading, 0.0, 0.0) for sc in scenarios for r in sc.robots],
                     dtype=float)
    # Per-agent state, one row per active robot (compacted when an arena leaves);
    # unpacked below in this order, and updated in place between compactions.
    agents = {
        'mode': np.full(n, int(Mode.STARTUP), dtype=np.int64),
        'mode_steps': np.zeros(n, dtype=np.int64),
        'memory': np.full((n, 2), np.nan),
        'has_memory': np.zeros(n, dtype=bool),
        'turn_target': np.zeros(n),
        'turn_side': np.ones(n),
        'last_turn_step': np.full(n, -1, dtype=np.int64),
        'backtracks': np.zeros(n, dtype=np.int64),
        'disconnected': np.zeros(n, dtype=np.int64),
        # The hybrid's state (Agent._retrace_steps, _history_budget, _seek_best, _seek_idle).
        'retrace': np.zeros(n, dtype=np.int64),
        'history_budget': np.zeros(n, dtype=np.int64),
        'seek_best': np.full(n, np.inf),
        'seek_idle': np.zeros(n, dtype=np.int64),
        'gathered': np.zeros(n, dtype=bool),
        # Back-tracks that grow (Agent._unheard_backtracks, backtrack_cap).
        'unheard': np.zeros(n, dtype=np.int64),
        'record': np.concatenate([a.rows for a in arenas]),
    }
    (mode, mode_steps, memory, has_memory, turn_target, turn_side, last_turn_step,
     backtracks, disconnected, retrace, history_budget, seek_best, seek_idle, gathered,
     unheard, record) = agents.values()
    max_turn = min(av.max_turn, lim.omega_max * p.period)
    recent_window = 5 * (p.b1 + p.b2)
    hybrid = behaviour == HYBRID
    stall = stall_steps(p)
    stall_radius = p.stall_radius * p.ccr
    # The cap for each count of back-tracks begun unheard, as the agent computes it.
    growth_caps = np.array([backtrack_cap(p, count) for count in range(MAX_GROWTH_STEPS + 2)])
    rear_guard = lasers and first.laser.rear
    reach_side = p.range_max if math.isfinite(p.range_max) else av.front_distance

    states = np.empty((longest + 1, total, 5))
    modes = np.zeros((longest + 1, total), dtype=np.int8)
    heard_count = np.zeros((longest + 1, total), dtype=np.int16)
    states[0] = state
    live = list(arenas)
    starts = np.array([a.start for a in live])

    joint = _JointLaser(arenas) if len(arenas) > 1 else None
    screening = len(arenas) > 1 and first.arena.contacts == 'solid'
    screen = _ContactScreen(live) if screening else None

    def cast(idx: np.ndarray, pos: np.ndarray, phi: np.ndarray, rear: bool = False):
        """Return the scans of active rows ``idx`` (ascending), each in its own arena."""
        if len(live) == 1:
            return live[0].laser.scan(idx, pos, phi, rear=rear)
        if joint is not None and joint.usable:
            return joint.cast(idx, pos, phi, rear)
        out = np.empty((len(idx), len(angles)))
        cuts = np.searchsorted(idx, starts).tolist() + [len(idx)]
        for a, arena in enumerate(live):
            lo, hi = cuts[a], cuts[a + 1]
            if hi > lo:
                sl = arena.active
                out[lo:hi] = arena.laser.scan(idx[lo:hi] - arena.start, pos[sl], phi[sl],
                                              rear=rear)
        return out

    for k in range(1, longest + 1):
        t = (k - 1) * period
        pos = state[:, 0:2].copy()
        phi, v = state[:, 2], state[:, 3]
        silent = np.empty(n, dtype=bool)
        for arena in live:
            silent[arena.active] = arena.zones.contains(pos[arena.active])
        slot = (k - 1) % ring
        ring_pos[slot] = pos
        ring_stamp[slot] = t
        ring_open[slot] = ~silent[rows] & ~silent[cols]

        # Zero-order hold per link, newest first, as DelayedHistory.sample_at.
        lookup = t - links.delay
        found, found_slot = hold_slots(ring_open, ring_stamp, lookup + STAMP_TOLERANCE, k,
                                       compiled)
        heard = found & (ring_stamp[found_slot] >= lookup - p.peer_timeout - 1e-9)
        values = ring_pos[found_slot, cols]
        count = np.bincount(rows[heard], minlength=n)
        connected = count > 0

        own = pos.copy()
        own_lookup = t - p.processing_delay + STAMP_TOLERANCE
        for lag in range(min(k, ring)):
            s = (k - 1 - lag) % ring
            if ring_stamp[s] <= own_lookup:
                own = ring_pos[s]
                break

        goal = np.full((n, 2), np.nan)
        r = np.full(n, np.inf)
        if connected.any():
            c = np.nonzero(connected)[0]
            total_c = row_sums(values, rows, heard, links.by_slot, n)[c]
            mean = total_c / count[c][:, None]
            u = mean - own[c]
            r[c] = math_map2(math.hypot, u[:, 0], u[:, 1])
            goal[c] = own[c] + u
            memory[c] = goal[c]
            has_memory[c] = True
        lost = ~connected
        unheard[connected] = 0
        if k > p.step_min:
            disconnected += lost
        if behaviour in ('history', HYBRID):
            h = np.nonzero(lost & has_memory)[0]
            if len(h):
                goal[h] = memory[h]
                r[h] = math_map2(math.hypot, memory[h, 0] - pos[h, 0], memory[h, 1] - pos[h, 1])
        if hybrid:
            # Gathered: every neighbour heard within the stall radius of the goal.
            e = np.nonzero(heard)[0]
            d = math_map2(math.hypot, values[e, 0] - goal[rows[e], 0],
                          values[e, 1] - goal[rows[e], 1])
            far = np.zeros(n, dtype=bool)
            far[rows[e][~(d <= stall_radius)]] = True
            gathered[:] = connected & ~far
            # Agent._track_progress, in the mode the step begins in.
            tracked = (mode == int(Mode.SEEK)) & connected
            reset = tracked & (~gathered | (r > stall_radius))
            better = tracked & ~reset & (r < seek_best - p.stall_progress)
            seek_best[:] = np.where(reset, np.inf, np.where(better, r, seek_best))
            seek_idle[:] = np.where(reset | better, 0,
                                    np.where(tracked, seek_idle + 1, seek_idle))

        # Scans on demand: the poses are those at the start of the step.
        scans = np.empty((n, len(angles))) if lasers else None
        have_scan = np.zeros(n, dtype=bool)

        def ensure_scans(idx: np.ndarray) -> None:
            missing = idx[~have_scan[idx]]
            if len(missing):
                scans[missing] = cast(missing, pos, phi)
                have_scan[missing] = True

        # Transitions, chained within the step as Agent.step does.
        stopped = np.abs(v) <= p.stop_speed
        active = np.ones(n, dtype=bool)
        for _ in range(len(Mode)):
            done = np.abs(wrap_angles(turn_target - phi)) <= p.heading_tolerance
            cap = growth_caps[np.minimum(unheard, MAX_GROWTH_STEPS + 1)]
            situation = SituationVec(behaviour, k, p.step_min, connected, r, p.ccr, stopped,
                                     mode_steps, p.b1, p.b2, cap + 2 * retrace, has_memory, done,
                                     p.finish_brake, history_budget, stall, seek_idle,
                                     stall_radius, gathered)
            new = next_modes(mode, situation)
            changed = active & (new != mode)
            if not changed.any():
                break
            # Agent._enter's entry actions.
            backing = changed & (new == int(Mode.BACKTRACK_BRAKE))
            backtracks += backing
            unheard += backing
            retrace[:] = np.where(backing, np.where(mode == int(Mode.HISTORY), mode_steps, 0),
                                  retrace)
            seeking_again = changed & (new == int(Mode.SEEK))
            seek_best[seeking_again] = np.inf
            seek_idle[seeking_again] = 0
            if hybrid:
                for i in np.nonzero(changed & (new == int(Mode.HISTORY)))[0].tolist():
                    history_budget[i] = 0 if not has_memory[i] else history_bound(
                        p, math.hypot(memory[i, 0] - pos[i, 0], memory[i, 1] - pos[i, 1]))
            turning = np.nonzero(changed & (new == int(Mode.TURN)))[0]
            if len(turning):
                if p.turn_side == 'left':
                    side = np.ones(len(turning))
                elif p.turn_side == 'right':
                    side = -np.ones(len(turning))
                else:
                    side = np.empty(len(turning))
                    for q, i in enumerate(turning.tolist()):
                        recent = last_turn_step[i] >= 0 and k - last_turn_step[i] <= recent_window
                        if recent or not lasers:
                            side[q] = turn_side[i] if recent else 1.0
                            continue
                        ensure_scans(np.array([i]))
                        free = np.minimum(valid_ranges(scans[i], p.range_min, p.range_max),
                                          reach_side)
                        left = float(free[angles > 0.0].sum())
                        right = float(free[angles < 0.0].sum())
                        side[q] = -1.0 if right > left else 1.0
                turn_side[turning] = side
                last_turn_step[turning] = k
                turn_target[turning] = wrap_angles(phi[turning] + side * p.phi_b)
            mode[:] = np.where(changed, new, mode)
            mode_steps[changed] = 0
            active = changed

        # Agent._act, per mode.
        v_cmd = speed_toward_zero_vec(v, lim.decel, p.period)
        turn = np.zeros(n)
        allowed = np.ones(n, dtype=bool)
        seeking = np.nonzero((mode == int(Mode.SEEK)) | (mode == int(Mode.HISTORY)))[0]
        if len(seeking):
            gx, gy = goal[seeking, 0], goal[seeking, 1]
            x, y = pos[seeking, 0], pos[seeking, 1]
            bearing = math_map2(math.atan2, gy - y, gx - x)
            turn[seeking] = wrap_angles(bearing - phi[seeking])
            target = np.full(len(seeking), lim.v_max)
            if behaviour == 'peer':
                distance = math_map2(math.hypot, gx - x, gy - y)
                target = pymin(lim.v_max, p.peer_gain * distance)
            if p.slow_turns:
                target = target * pymax(0.0, math_map(math.cos, turn[seeking]))
            v_cmd[seeking] = speed_up_vec(v[seeking], target, lim.accel, lim.decel, p.period)
        back = np.nonzero(mode == int(Mode.BACKTRACK))[0]
        if len(back):
            vb = v[back]
            v_cmd[back] = np.where(vb > 0.0, v_cmd[back],
                                   pymax(vb - lim.accel * p.period, lim.v_min))
            allowed[back] = vb > 0.0
        turn_rows = np.nonzero(mode == int(Mode.TURN))[0]
        if len(turn_rows):
            turn[turn_rows] = wrap_angles(turn_target[turn_rows] - phi[turn_rows])
            allowed[turn_rows] = False
        detour = np.nonzero(mode == int(Mode.DETOUR))[0]
        if len(detour):
            v_cmd[detour] = speed_up_vec(v[detour], lim.v_max, lim.accel, lim.decel, p.period)

        turn = pyclip(turn, -max_turn, max_turn)
        if rear_guard:
            # Agent.step's rear guard, row by row with its own function.
            reversing = np.nonzero(v_cmd < 0.0)[0]
            if len(reversing):
                behind = cast(reversing, pos, phi, rear=True)
                for q, i in enumerate(reversing.tolist()):
                    back = -min(float(v[i]), 0.0)
                    if rear_blocked(behind[q], angles, av, p.range_min, p.range_max,
                                    distance_to_stop(back, p.period, lim.decel), 1.0):
                        v_cmd[i] = speed_toward_zero(float(v[i]), lim.decel, p.period)
        if lasers:
            using = np.nonzero(allowed & (v_cmd > 0.0))[0]
            if len(using):
                ensure_scans(using)
                speed = pymax(v[using], 0.0)
                stopping = distance_to_stop(speed, p.period, lim.decel)
                a_turn, a_halt, _ = avoid_many(scans[using], angles, turn[using], av,
                                               p.range_min, p.range_max, stopping,
                                               speed / lim.v_max, compiled, r[using])
                turn[using] = pyclip(a_turn, -max_turn, max_turn)
                halted = using[a_halt]
                v_cmd[halted] = speed_toward_zero_vec(v[halted], lim.decel, p.period)
        mode_steps += 1
        omega = pyclip(turn / p.period, -lim.omega_max, lim.omega_max)

        # The bases: limits, exact step, the contact rule (the same code as Bases).
        if compiled:
            v_new, omega_new, proposed = kernels.plant(
                state, np.column_stack([v_cmd, omega]), np.zeros(n, dtype=bool),
                first.motion, period)
        else:
            v_new, omega_new = limit_commands(v, v_cmd, omega, first.motion, period)
            proposed = unicycle_steps(state, v_new, omega_new, period)
        after = np.empty((n, 5))
        solve = screen.flagged(state, v_new, period) if screen is not None \
            else np.ones(len(live), dtype=bool)
        for a, arena in enumerate(live):
            sl = arena.active
            if solve[a]:
                after[sl], found_contacts, _ = resolve_step(
                    first.arena.contacts, arena.solver, arena.world, arena.blocked,
                    arena.robot_contacts, state[sl], v_new[sl], omega_new[sl], proposed[sl],
                    period)
            else:               # no candidate pair: the solver would move nothing
                after[sl], found_contacts = proposed[sl], []
            arena.contacts.update(k, found_contacts, after[sl], mode[sl])
        state = after

        states[k, record] = state
        modes[k, record] = mode
        heard_count[k, record] = count

        # The arenas that stop here leave the batch.
        leaving = []
        for arena in live:
            sl = arena.active
            if settled_step(state[sl], mode[sl], modes[k - 1, arena.rows]):
                arena.quiet += 1
            else:
                arena.quiet = 0
            if (early_stop and arena.quiet >= arena.settle) or k >= arena.steps:
                results[arena.index] = _finish(arena, behaviour, states, modes, heard_count, k,
                                               backtracks[sl], disconnected[sl])
                leaving.append(arena)
        if leaving:
            if len(leaving) == len(live):
                break
            keep = np.ones(n, dtype=bool)
            for arena in leaving:
                keep[arena.active] = False
            live = [a for a in live if a not in leaving]
            start = 0
            for arena in live:
                arena.start = start
                start += arena.n
            starts = np.array([a.start for a in live])
            kept_links = keep[rows]
            ring_open = ring_open[:, kept_links]
            ring_pos = ring_pos[:, keep]
            state = state[keep]
            for name in agents:
                agents[name] = agents[name][keep]
            (mode, mode_steps, memory, has_memory, turn_target, turn_side, last_turn_step,
             backtracks, disconnected, retrace, history_budget, seek_best, seek_idle, gathered,
             unheard, record) = agents.values()
            links = _joined_links(live)
            rows, cols = links.rows, links.cols
            n = len(state)
            screen = _ContactScreen(live) if screening else None
            if joint is not None:
                joint.layout(live)
    return results


def _finish(arena: _Arena, behaviour: str, states: np.ndarray, modes: np.ndarray,
            heard_count: np.ndarray, last: int, backtracks: np.ndarray,
            disconnected: np.ndarray) -> RunResult:
    """Return the judged run of ``arena``, stepped to step ``last``."""
    cut = slice(0, last + 1)
    result = finish_run(arena.scenario, behaviour, arena.seed,
                        np.ascontiguousarray(states[cut, arena.rows]),
                        np.ascontiguousarray(modes[cut, arena.rows]),
                        np.ascontiguousarray(heard_count[cut, arena.rows]), last, arena.steps,
                        backtracks.tolist(), disconnected.tolist(), arena.contacts)
    result.extra['path'] = 'vectorised'
    return result


__all__ = ['avoid_many', 'batch_signature', 'CulledBlocked', 'CulledPolygons',
           'free_sector_offsets', 'grid_candidates', 'hold_slots', 'limit_commands', 'mirrors',
           'next_modes', 'pyclip', 'pymax', 'pymin', 'robot_contacts_fast', 'row_sums',
           'rules_many', 'simulate_many', 'simulate_vectorised', 'SituationVec', 'SubsetLaser',
           'SUPPORTED_BEHAVIOURS', 'TRANSITIONS_VEC', 'unicycle_steps', 'unmirrored_options',
           'wrap_angles']
