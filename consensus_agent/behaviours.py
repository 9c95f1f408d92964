"""
The consensus behaviours as one explicit state machine (paper sections 2-4).

An :class:`Agent` is driven one control step at a time: peers' broadcasts go
in through :meth:`Agent.receive` (already filtered for no-comm zones), and
:meth:`Agent.step` takes the agent's own measured state and laser scan and
returns a velocity :class:`Command` for the next period.  The batch simulator
and the ROS agent node both drive this same class.

Behaviours:

``memoryless`` (paper Case 1)
    On loss of communication brake to a halt and wait for it to come back.
``peer`` (Case 2)
    A saturated linear consensus law, speed = min(v_max, gain * r) toward the
    neighbours' centre; like the laws the paper compares with, it has nothing
    to do on loss of communication but stop.
``backtracking`` (Case 3)
    On loss brake, reverse for at least ``b1`` steps and on until
    communication is back, brake, turn by ``phi_b``, drive ``b2`` steps, then
    steer for the consensus point again.
``history`` (Case 4)
    On loss keep going toward the last consensus point computed while
    connected and halt within ``ccr`` of it; recompute when heard again.
``history_backtrack`` (ours, beyond the paper)
    History following while cut off, with back-tracking as the way out of
    history following's false consensus and of a seek that has stalled.
    The rule:

    * on loss of communication with a remembered point: ``HISTORY``, as
      ``history`` does (with no point yet: ``BACKTRACK_BRAKE`` at once);
    * in ``HISTORY``, heard again: ``SEEK``, as ``history`` does;
    * in ``HISTORY``, still cut off and either within ``ccr`` of the
      remembered point (where ``history`` would halt for good: the false
      consensus of the paper's Fig. 7) or cut off in ``HISTORY`` longer than
      the bound ``r0 / v_max + history_timeout`` (``r0``: the distance to the
      remembered point on entering ``HISTORY``; ``history_timeout`` is
      ``consensus.history_timeout_s``, default 10 s; the bound is rounded up
      to whole steps): ``BACKTRACK_BRAKE``, and from there exactly the
      back-tracking sequence ``BACKTRACK`` -> ``BACKTRACK_STOP`` -> ``TURN``
      -> ``DETOUR`` -> ``SEEK``, back-tracking again from ``DETOUR`` while
      still cut off;
    * the first reverse after ``HISTORY`` may run longer than
      ``backtrack_max_steps``: up to ``backtrack_max_steps + 2 m``, where
      ``m`` is the number of steps spent in ``HISTORY``, so that an agent
      that followed its memory deep into a no-comm zone can retrace its way
      out (it still stops reversing as soon as it is heard, after ``b1``
      steps at least);
    * in ``SEEK``, connected, when the seek has stalled near a gathered
      group: back-track (``BACKTRACK_BRAKE`` and the sequence above; heard,
      the reverse lasts ``b1`` steps).  A seek step counts toward the stall
      while the agent is outside ``ccr`` but within ``stall_radius * ccr``
      (default 3, i.e. 90 px at ccr 30 px) of the consensus point *and*
      every neighbour it hears is within ``stall_radius * ccr`` of that
      point too (the point is the mean of the neighbours heard, so the
      agent knows both); the seek has stalled when ``stall_timeout``
      (default 30 s, rounded up to whole steps) of such steps pass in a row
      without its distance ``r`` to the point falling by ``stall_progress``
      (default 1 length unit) below the least ``r`` since the count began.  A seek
      step that is not near (the agent or a heard neighbour beyond the
      radius) starts the count over, and so does every new ``SEEK``.
      ``stall_timeout``, ``stall_progress`` and ``stall_radius`` are
      :class:`AgentParams` fields, not scenario keys.  This is the way out
      of a livelock that history following shares: when the group's meeting
      point lies on an obstacle, no agent can come within ``ccr`` of it,
      and the agents circle the obstacle at full speed for good, 45-75 px
      from the point, each pushed aside by its laser avoidance, while their
      mean stays on the obstacle.  A back-track takes one agent off the
      circle for a while and shifts the meeting point; after one or a few
      of them it is off the obstacle.  The two nearness conditions keep the
      rule out of ordinary travel: an agent far from the point, or one
      chasing a point that still moves because a neighbour is on its way
      from afar, does not stall (without them, 20 s without progress also
      fired on the way and made the hybrid 1.1 to 3.8 times slower than
      history following on 22 of the 600 arenas of the study);
    * it never enters ``WAIT`` or ``HISTORY_HALTED``: it does not halt for
      good while it hears nobody.  While connected it is ``history``, but
      for the stalled seek.

    The bound is relative to the straight drive because a flat one cuts off
    the very thing history following is for: crossing a 100 px zone at the
    paper's 10 px/s takes about 11 s, and in the reference layout of case
    B-1 a flat 10 s bound turns history following's 84.2 s into 123.8 s
    (two agents give up mid-zone and reverse out).  The slack
    ``history_timeout`` is the time allowed for acceleration, avoidance
    and detours; the bound exists for an agent that is blocked on the way
    (an obstacle or a robot in a zone) and would otherwise push forever.

Turn side after a back-track (left open by the paper): by default always to
the left, i.e. by +phi_b, counter-clockwise as REP 103 counts angles, which is
the literal reading of the paper's "change the heading by phi_b".  Repeated
back-tracks then walk the agent around a zone along one side.  ``right`` turns
by -phi_b, and ``laser`` turns toward the half of the laser scan with more
free space at the first back-track and keeps that side for repeats within
5 (b1 + b2) steps.  Alternating sides is not offered: it swings an agent back
and forth in front of a zone and it never gets around.
"""

from dataclasses import dataclass, field, replace
import enum
import math
from typing import Dict, Iterable, Mapping, Optional, Sequence, Tuple

from consensus_agent import avoidance_kernels
from consensus_agent.avoidance import (avoid, halt_side_after, rear_blocked, RULE_HALT,
                                       RULE_NONE, valid_ranges)
from consensus_agent.compiled import use_compiled
from consensus_agent.consensus import consensus_input, DelayedHistory
from consensus_agent.geometry import wrap_angle
from consensus_agent.laser import centre_scan, has_offset, ranges_to_discs
from consensus_agent.model import clip, UnicycleState
from consensus_agent.scenario import AvoidanceParams, MotionLimits, Scenario
import numpy as np

BEHAVIOURS = ('memoryless', 'peer', 'backtracking', 'history', 'history_backtrack')
#: The paper's behaviours (its Table 1), without the hybrid of ours.
PAPER_BEHAVIOURS = BEHAVIOURS[:4]
#: History following that back-tracks out of a false consensus.
HYBRID = 'history_backtrack'
#: Behaviours that follow a remembered consensus point while cut off.
_MEMORY_BEHAVIOURS = ('history', HYBRID)


class Mode(enum.IntEnum):
    """Named states of the behaviour state machine."""

    STARTUP = 0          # steps 1..step_min: broadcast only
    SEEK = 1             # drive toward the consensus point
    BRAKE = 2            # inside ccr: braking to a halt
    HALTED = 3           # inside ccr, at rest
    WAIT = 4             # cut off (memoryless, peer): brake and wait
    BACKTRACK_BRAKE = 5  # cut off: brake before reversing
    BACKTRACK = 6        # reversing along the path
    BACKTRACK_STOP = 7   # heard again: brake out of the reverse
    TURN = 8             # turn in place by phi_b
    DETOUR = 9           # drive b2 steps on the new heading
    HISTORY = 10         # cut off: drive toward the remembered point
    HISTORY_HALTED = 11  # at the remembered point, still cut off


MODE_NAMES = tuple(m.name for m in Mode)
#: The beams of a robot without a laser when it avoids its neighbours' broadcast
#: positions (avoidance.neighbours): 181 over the front half-plane, as the paper's laser.
VIRTUAL_BEAMS = tuple(math.radians(k - 90.0) for k in range(181))

#: Modes in which an agent believes it has arrived and holds still.
ARRIVED_MODES = frozenset({Mode.BRAKE, Mode.HALTED, Mode.HISTORY_HALTED})


@dataclass(frozen=True)
class AgentParams:
    """Everything one agent needs, in scenario length units and seconds."""

    period: float
    limits: MotionLimits
    ccr: float
    step_min: int
    b1: int
    b2: int
    phi_b: float
    backtrack_max_steps: int
    processing_delay: float
    link_delays: Mapping[int, float]      # neighbour id -> tau_j, seconds
    peer_gain: float
    peer_timeout: float                   # a neighbour is heard if fresher
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    range_min: float = 0.0
    range_max: float = math.inf
    stop_speed: float = 1e-9              # |v| at or below this is at rest
    # A turn within this of its target is done (ours: 1 deg; a real base cannot land a
    # turn exactly: ARIA rounds rotation to whole deg/s, a 0.2 s step to 0.2 deg).
    heading_tolerance: float = math.radians(1.0)
    turn_side: str = 'left'               # left, right or laser
    history_timeout: float = 10.0         # s, history_backtrack: slack over the drive
    stall_timeout: float = 30.0           # s, history_backtrack: longest stalled seek (see below)
    stall_progress: float = 1.0           # length, history_backtrack: least fall in r that counts
    stall_radius: float = 3.0             # ccr, history_backtrack: a seek stalls only this near
    laser_mount: Tuple[float, float, float] = (0.0, 0.0, 0.0)   # scanner in the body frame
    robot_radius: float = 0.0             # length: the body, for the neighbours' discs
    finish_brake: bool = False            # ours: a brake in the circle ends at rest
    slow_turns: bool = False              # ours: seek speed scaled by cos(heading error)
    backtrack_growth: float = 1.0         # ours: each back-track still unheard reverses longer

    @classmethod
    def from_scenario(cls, scenario: Scenario, index: int, **overrides) -> 'AgentParams':
        """
        Build the parameters of robot ``index`` (zero-based) of a scenario.

        Link delays are keyed by the neighbours' 1-based robot ids.
        """
        c, period = scenario.consensus, scenario.step_s
        delays = {j + 1: scenario.link_delay_s[index][j] for j in scenario.neighbours(index)}
        params = cls(
            period=period, limits=scenario.motion, ccr=c.ccr, step_min=c.step_min,
            b1=c.b1, b2=c.b2, phi_b=c.phi_b, backtrack_max_steps=c.backtrack_max_steps,
            processing_delay=c.processing_delay_s, link_delays=delays,
            peer_gain=c.peer_gain, peer_timeout=c.peer_timeout_s, turn_side=c.turn_side,
            history_timeout=c.history_timeout_s, avoidance=scenario.avoidance,
            range_min=scenario.laser.range_min, range_max=scenario.laser.range_max,
            laser_mount=scenario.laser.mount, robot_radius=scenario.robot_radius,
            finish_brake=c.finish_brake, slow_turns=c.slow_turns,
            backtrack_growth=c.backtrack_growth)
        return replace(params, **overrides) if overrides else params


@dataclass(slots=True)
class Situation:
    """
    What the transition functions may look at, for one step.

    A value the transition functions read and never change (make another
    with :func:`dataclasses.replace`).  Not frozen: every agent builds one or
    more each control step, and a frozen dataclass takes four times as long
    to build (6 us against 1.6 us here), a tenth of a simulated agent's step.
    """

    behaviour: str
    step: int               # 1-based control step
    step_min: int
    connected: bool         # heard at least one neighbour this step
    r: float                # distance to the goal (live or remembered)
    ccr: float
    stopped: bool
    mode_steps: int         # steps completed in the current mode
    b1: int
    b2: int
    backtrack_max_steps: int
    has_memory: bool        # a remembered consensus point exists
    turn_done: bool
    history_timeout_steps: int = 50     # history_backtrack: longest stay in HISTORY, steps
    stall_steps: int = 100              # history_backtrack: longest stalled seek, steps
    seek_idle_steps: int = 0            # history_backtrack: stalled-seek steps counted so far
    stall_radius: float = 90.0          # history_backtrack: near the goal, length (3 ccr)
    gathered: bool = True               # history_backtrack: all heard within stall_radius of goal
    finish_brake: bool = False          # ours: BRAKE ends at rest before SEEK again


@dataclass(frozen=True)
class Command:
    """The output of one control step."""

    v: float                # speed to reach by the end of the step
    omega: float            # turn rate held over the step, rad/s
    mode: Mode
    r: float                # the distance the agent steered by
    heard: Tuple[int, ...]  # neighbour ids heard this step
    rule: int = RULE_NONE   # avoidance rule that fired
    goal: Optional[Tuple[float, float]] = None


@dataclass
class Counters:
    """Per-agent tallies over a run."""

    backtracks: int = 0
    disconnected_steps: int = 0
    path_length: float = 0.0
    avoidance_halts: int = 0
    rear_halts: int = 0         # reverses stopped by the rear guard


# --- transitions: each a small function of the situation --------------------

def lost_mode(s: Situation) -> Mode:
    """Return the mode an agent enters when it hears nobody."""
    if s.behaviour == 'backtracking':
        return Mode.BACKTRACK_BRAKE
    if s.behaviour == HYBRID:
        return hybrid_lost_mode(s)
    if s.behaviour == 'history' and s.has_memory:
        return Mode.HISTORY
    return Mode.WAIT


def from_startup(s: Situation) -> Mode:
    """Leave STARTUP once the broadcast-only steps are over."""
    return Mode.SEEK if s.step > s.step_min else Mode.STARTUP


def from_seek(s: Situation) -> Mode:
    """Stop seeking when cut off or inside the consensus circle."""
    if not s.connected:
        return lost_mode(s)
    if s.behaviour == HYBRID and seek_stalled(s):
        return Mode.BACKTRACK_BRAKE
    return Mode.BRAKE if s.r <= s.ccr else Mode.SEEK


def from_brake(s: Situation) -> Mode:
    """
    Finish braking into HALTED, or go back to seeking.

    The paper's rule seeks again as soon as ``r > ccr``; with
    ``finish_brake`` the robot first comes to rest.
    """
    if not s.connected:
        return lost_mode(s)
    if s.r > s.ccr and (s.stopped or not s.finish_brake):
        return Mode.SEEK
    return Mode.HALTED if s.stopped else Mode.BRAKE


def from_halted(s: Situation) -> Mode:
    """Hold until the consensus point moves away or communication is lost."""
    if not s.connected:
        return lost_mode(s)
    return Mode.SEEK if s.r > s.ccr else Mode.HALTED


def from_wait(s: Situation) -> Mode:
    """Resume when any neighbour is heard again."""
    if s.behaviour == HYBRID:
        return leave_hold_hybrid(s)
    return Mode.SEEK if s.connected else Mode.WAIT


def from_backtrack_brake(s: Situation) -> Mode:
    """Start reversing once at rest."""
    return Mode.BACKTRACK if s.stopped else Mode.BACKTRACK_BRAKE


def from_backtrack(s: Situation) -> Mode:
    """Reverse for b1 steps and on until heard again (capped)."""
    if (s.mode_steps >= s.b1 and s.connected) or s.mode_steps >= s.backtrack_max_steps:
        return Mode.BACKTRACK_STOP
    return Mode.BACKTRACK


def from_backtrack_stop(s: Situation) -> Mode:
    """Turn once the reverse has been braked to rest."""
    return Mode.TURN if s.stopped else Mode.BACKTRACK_STOP


def from_turn(s: Situation) -> Mode:
    """Set off on the detour once the turn by phi_b is done."""
    return Mode.DETOUR if s.turn_done else Mode.TURN


def from_detour(s: Situation) -> Mode:
    """Drive b2 steps, back-tracking again if cut off."""
    if not s.connected:
        return Mode.BACKTRACK_BRAKE
    if s.r <= s.ccr:
        return Mode.BRAKE
    return Mode.SEEK if s.mode_steps >= s.b2 else Mode.DETOUR


def from_history(s: Situation) -> Mode:
    """Follow the remembered point until heard again or arrived there."""
    if s.behaviour == HYBRID:
        return from_history_hybrid(s)
    if s.connected:
        return Mode.SEEK
    return Mode.HISTORY_HALTED if s.r <= s.ccr else Mode.HISTORY


def from_history_halted(s: Situation) -> Mode:
    """Hold at the remembered point until heard again."""
    if s.behaviour == HYBRID:
        return leave_hold_hybrid(s)
    if s.connected:
        return Mode.SEEK
    return Mode.HISTORY if s.r > s.ccr else Mode.HISTORY_HALTED


# --- history_backtrack: history following with back-tracking as the way out -------

def hybrid_lost_mode(s: Situation) -> Mode:
    """Follow the remembered point when cut off; with none yet, back-track at once."""
    return Mode.HISTORY if s.has_memory else Mode.BACKTRACK_BRAKE


def history_exhausted(s: Situation) -> bool:
    """Return True when the remembered point is reached or followed too long, still cut off."""
    return not s.connected and (s.r <= s.ccr or s.mode_steps >= s.history_timeout_steps)


def seek_stalled(s: Situation) -> bool:
    """Return True when a seek near a gathered goal went ``stall_steps`` without progress."""
    return (s.connected and s.gathered and s.ccr < s.r <= s.stall_radius
            and s.seek_idle_steps >= s.stall_steps)


def from_history_hybrid(s: Situation) -> Mode:
    """Follow the remembered point; back-track instead of halting there while cut off."""
    if s.connected:
        return Mode.SEEK
    return Mode.BACKTRACK_BRAKE if history_exhausted(s) else Mode.HISTORY


def leave_hold_hybrid(s: Situation) -> Mode:
    """Leave a holding mode the hybrid never uses (WAIT, HISTORY_HALTED): it does not wait."""
    return Mode.SEEK if s.connected else hybrid_lost_mode(s)


TRANSITIONS = {
    Mode.STARTUP: from_startup, Mode.SEEK: from_seek, Mode.BRAKE: from_brake,
    Mode.HALTED: from_halted, Mode.WAIT: from_wait,
    Mode.BACKTRACK_BRAKE: from_backtrack_brake, Mode.BACKTRACK: from_backtrack,
    Mode.BACKTRACK_STOP: from_backtrack_stop, Mode.TURN: from_turn,
    Mode.DETOUR: from_detour, Mode.HISTORY: from_history,
    Mode.HISTORY_HALTED: from_history_halted,
}


def next_mode(mode: Mode, s: Situation) -> Mode:
    """Return the mode that follows ``mode`` in situation ``s``."""
    return TRANSITIONS[mode](s)


# --- speed profiles -----------------------------------------------------------

def speed_toward_zero(v: float, decel: float, period: float) -> float:
    """Return the speed after one step of braking with ``decel`` toward rest."""
    dv = decel * period
    if v > 0.0:
        return max(v - dv, 0.0)
    if v < 0.0:
        return min(v + dv, 0.0)
    return 0.0


def speed_up(v: float, target: float, accel: float, decel: float, period: float) -> float:
    """Return the speed after one step toward ``target`` (+a up, -d down)."""
    if v < target:
        return min(v + accel * period, target)
    if v > target:
        return max(v - decel * period, target)
    return v


# --- the agent ------------------------------------------------------------------

#: ``backtrack_growth``: the reverse's cap grows over at most this many back-tracks.
MAX_GROWTH_STEPS = 4


def distance_to_stop(speed, period: float, decel: float):
    """Return how far a robot at ``speed`` (>= 0, or an array) travels: a step, then braking."""
    return speed * period + speed * speed / (2.0 * decel)


def stall_steps(params: 'AgentParams') -> int:
    """Return the hybrid's longest stalled seek in whole steps (``stall_timeout``, rounded up)."""
    return max(1, math.ceil(params.stall_timeout / params.period - 1e-9))


def backtrack_cap(params: 'AgentParams', unheard: int) -> int:
    """
    Return the cap on a back-track's reverse, in steps.

    ``backtrack_max_steps``; with ``backtrack_growth`` g > 1 (ours), the
    back-track that is the ``unheard``-th in a row begun without hearing
    anyone since the one before may reverse g times longer than the one
    before, up to g**MAX_GROWTH_STEPS times the cap (:data:`MAX_GROWTH_STEPS`),
    so a robot cut off inside a zone larger than its back-track's loop
    (reverse, turn by phi_b the same way, reverse ...) spirals out of it.
    """
    if params.backtrack_growth == 1.0 or unheard <= 1:
        return params.backtrack_max_steps
    k = min(unheard - 1, MAX_GROWTH_STEPS)
    return int(math.ceil(params.backtrack_max_steps * params.backtrack_growth ** k - 1e-9))


def history_bound(params: 'AgentParams', distance: float) -> int:
    """Return the steps the hybrid may follow a memory ``distance`` away: drive plus slack."""
    seconds = distance / params.limits.v_max + params.history_timeout
    return max(1, math.ceil(seconds / params.period - 1e-9))


class Agent:
    """One robot's consensus controller: receive peers, step, command."""

    def __init__(self, agent_id: int, neighbours: Iterable[int], behaviour: str,
                 params: AgentParams):
        """Create agent ``agent_id`` that hears the robots ``neighbours``."""
        if behaviour not in BEHAVIOURS:
            raise ValueError(f'unknown behaviour {behaviour!r}; expected one of '
                             f'{", ".join(BEHAVIOURS)}')
        self.agent_id = agent_id
        self.neighbours = tuple(neighbours)
        if agent_id in self.neighbours:
            raise ValueError(f'agent {agent_id} lists itself as a neighbour')
        missing = [j for j in self.neighbours if j not in params.link_delays]
        if missing:
            raise ValueError(f'no link delay for neighbours {missing}')
        self.behaviour = behaviour
        self.params = params
        horizon = max([params.processing_delay, *params.link_delays.values()]) \
            + params.peer_timeout + 2.0 * params.period
        self._horizon = horizon
        self._peers: Dict[int, DelayedHistory] = {
            j: DelayedHistory(horizon) for j in self.neighbours}
        self._own = DelayedHistory(horizon)
        self.counters = Counters()
        self.mode = Mode.STARTUP
        self.mode_steps = 0
        self.step_count = 0
        self.memory: Optional[Tuple[float, float]] = None
        self._turn_target = 0.0
        self._turn_side = 1.0
        self._last_turn_step: Optional[int] = None
        self._last_xy: Optional[Tuple[float, float]] = None
        self._retrace_steps = 0
        self._history_budget = 0
        self._seek_best = math.inf
        self._seek_idle = 0
        self._unheard_backtracks = 0
        self._halt_side = 0
        self._halt_steps = 0
        # How long rule 1's commitment lasts (avoidance.commit_turn): the steps
        # it takes to brake from full speed.
        self._commit_steps = max(1, math.ceil(
            params.limits.v_max / (params.limits.decel * params.period) - 1e-9))
        self._stall_steps = stall_steps(params)
        self._stall_radius = params.stall_radius * params.ccr
        if use_compiled():              # compile the avoidance kernels now, not in a step
            avoidance_kernels.warm_up()

    # -- input ---------------------------------------------------------------
    def receive(self, peer_id: int, stamp: float, x: float, y: float) -> bool:
        """Take a neighbour's broadcast; return False if not a neighbour or not finite."""
        history = self._peers.get(peer_id)
        if history is None or not (math.isfinite(stamp) and math.isfinite(x)
                                   and math.isfinite(y)):
            return False
        history.add(stamp, (float(x), float(y)))
        return True

    def reset(self) -> None:
        """Forget histories, memory and tallies and start over (e.g. on a clock jump)."""
        for history in self._peers.values():
            history.clear()
        self._own.clear()
        self.memory = None
        self.mode = Mode.STARTUP
        self.mode_steps = 0
        self.step_count = 0
        self._last_xy = None
        self.counters = Counters()
        self._turn_target = 0.0
        self._turn_side = 1.0
        self._last_turn_step = None
        self._retrace_steps = 0
        self._history_budget = 0
        self._seek_best = math.inf
        self._seek_idle = 0
        self._unheard_backtracks = 0
        self._halt_side = 0
        self._halt_steps = 0

    def heard(self, t: float) -> Tuple[Tuple[int, Tuple[float, float]], ...]:
        """Return (id, delayed position) of every neighbour heard at time ``t``."""
        out = []
        for j in self.neighbours:
            lookup = t - self.params.link_delays[j]
            sample = self._peers[j].sample_at(lookup)
            if sample is not None and sample[0] >= lookup - self.params.peer_timeout - 1e-9:
                out.append((j, sample[1]))
        return tuple(out)

    # -- one control step ----------------------------------------------------
    def step(self, t: float, state: UnicycleState,
             scan: Optional[Tuple[Sequence[float], Sequence[float]]] = None,
             rear: Optional[Tuple[Sequence[float], Sequence[float]]] = None) -> Command:
        """
        Run one control step at time ``t`` (s); ``scan`` is (ranges, angles).

        The scan is the scanner's own (``params.laser_mount``); the rules see it
        from the robot's centre (:func:`consensus_agent.laser.centre_scan`).
        ``rear``, where the robot has a scanner looking backward, is read by the
        rear guard: a reversing robot brakes when something is close behind
        it (:func:`consensus_agent.avoidance.rear_blocked`).  With
        ``avoidance.neighbours`` the neighbours heard are added to both scans
        as discs where their broadcasts say they will be.
        """
        p = self.params
        if scan is not None and has_offset(p.laser_mount):
            scan = centre_scan(scan[0], scan[1], p.laser_mount)
        self.step_count += 1
        xy = (state.x, state.y)
        if self._last_xy is not None:
            self.counters.path_length += math.hypot(xy[0] - self._last_xy[0],
                                                    xy[1] - self._last_xy[1])
        self._last_xy = xy
        self._own.add(t, xy)

        heard = self.heard(t)
        connected = bool(heard)
        if connected:
            self._unheard_backtracks = 0
        goal = None
        r = math.inf
        if connected:
            own_sample = self._own.sample_at(t - p.processing_delay)
            own = own_sample[1] if own_sample is not None else xy
            ux, uy = consensus_input(own, [pos for _, pos in heard])
            r = math.hypot(ux, uy)
            goal = (own[0] + ux, own[1] + uy)
            self.memory = goal
        else:
            if self.step_count > p.step_min:
                self.counters.disconnected_steps += 1
            if self.behaviour in _MEMORY_BEHAVIOURS and self.memory is not None:
                goal = self.memory
                r = math.hypot(goal[0] - xy[0], goal[1] - xy[1])

        gathered = False
        if self.behaviour == HYBRID:
            gathered = connected and all(
                math.hypot(pos[0] - goal[0], pos[1] - goal[1]) <= self._stall_radius
                for _, pos in heard)
            self._track_progress(connected, r, gathered)
        situation = self._situation(connected, r, state, gathered)
        for _ in range(len(Mode)):
            new = next_mode(self.mode, situation)
            if new == self.mode:
                break
            self._enter(new, state, scan)
            situation = self._situation(connected, r, state, gathered)

        v_cmd, turn, avoid_allowed = self._act(state, goal)
        rule = RULE_NONE
        max_turn = min(p.avoidance.max_turn, p.limits.omega_max * p.period)
        goal_error = turn
        turn = clip(turn, -max_turn, max_turn)
        if p.avoidance.neighbours and heard and (v_cmd != 0.0 or state.v != 0.0):
            scan, rear = self._with_neighbours(t, state, heard, scan, rear)
        if v_cmd < 0.0 and rear is not None:
            back = -min(state.v, 0.0)
            stopping = distance_to_stop(back, p.period, p.limits.decel)
            # The whole clearance, whatever the speed: a reverse is a way out, never
            # a way into a tight group, and from rest a guard without room behind
            # would let the robot creep back into what it touches.
            if rear_blocked(rear[0], rear[1], p.avoidance, p.range_min, p.range_max,
                            stopping, 1.0):
                self.counters.rear_halts += 1
                v_cmd = speed_toward_zero(state.v, p.limits.decel, p.period)
        result = None
        if scan is not None and avoid_allowed and v_cmd > 0.0:
            speed = max(state.v, 0.0)
            stopping = distance_to_stop(speed, p.period, p.limits.decel)
            result = avoid(scan[0], scan[1], turn, p.avoidance, p.range_min, p.range_max,
                           stopping, speed / p.limits.v_max, goal_error, self._halt_side, r)
            rule = result.rule
            turn = clip(result.turn, -max_turn, max_turn)
            if result.halt:
                self.counters.avoidance_halts += 1
                v_cmd = speed_toward_zero(state.v, p.limits.decel, p.period)
        if p.avoidance.commit_turn:
            self._halt_side, self._halt_steps = halt_side_after(
                result, self._halt_side, self._halt_steps, self._commit_steps)
        self.mode_steps += 1
        # Clip again: turn / period may round one ulp above omega_max.
        omega = clip(turn / p.period, -p.limits.omega_max, p.limits.omega_max)
        return Command(v=v_cmd, omega=omega, mode=self.mode, r=r,
                       heard=tuple(j for j, _ in heard), rule=rule, goal=goal)

    def _with_neighbours(self, t: float, state: UnicycleState, heard, scan, rear):
        """
        Return the scans with the neighbours heard added where they will be.

        Each neighbour's last two broadcasts (as delayed as the consensus input
        sees them) give its velocity; it is seen as discs of the robot's radius
        at its extrapolated positions now, one period on and once this robot
        could have stopped.  Readings beyond the laser's range stay ``inf``.
        A robot without a laser sees the discs alone, on :data:`VIRTUAL_BEAMS`:
        it avoids the neighbours it hears, from their broadcasts.
        """
        p = self.params
        speed = abs(state.v)
        horizon = (0.0, p.period, p.period + speed / p.limits.decel)
        centres = []
        for j, _ in heard:
            samples = self._peers[j].samples_at(t - p.link_delays[j], 2)
            (s1, p1), (s2, p2) = samples[0], samples[-1]
            vx = (p2[0] - p1[0]) / (s2 - s1) if s2 > s1 else 0.0
            vy = (p2[1] - p1[1]) / (s2 - s1) if s2 > s1 else 0.0
            for h in horizon:
                dt = t + h - s2
                centres.append((p2[0] + vx * dt, p2[1] + vy * dt))
        origin = (state.x, state.y)

        def merged(view, heading):
            if view is None:
                return None
            seen = ranges_to_discs(view[1], heading, origin, centres, p.robot_radius)
            seen = np.where(seen <= p.range_max, seen, np.inf)
            return np.minimum(np.asarray(view[0], dtype=float), seen), view[1]

        if scan is None:           # no laser: the discs alone, on the scenario's beams
            scan = (np.full(len(VIRTUAL_BEAMS), np.inf), VIRTUAL_BEAMS)
        if rear is None:           # no rear scanner: the discs alone
            rear = (np.full(len(scan[1]), np.inf), scan[1])
        return merged(scan, state.phi), merged(rear, state.phi + math.pi)

    def _situation(self, connected: bool, r: float, state: UnicycleState,
                   gathered: bool) -> Situation:
        p = self.params
        return Situation(
            behaviour=self.behaviour, step=self.step_count, step_min=p.step_min,
            connected=connected, r=r, ccr=p.ccr,
            stopped=abs(state.v) <= p.stop_speed, mode_steps=self.mode_steps,
            b1=p.b1, b2=p.b2,
            backtrack_max_steps=self._backtrack_cap() + 2 * self._retrace_steps,
            has_memory=self.memory is not None,
            turn_done=abs(wrap_angle(self._turn_target - state.phi)) <= p.heading_tolerance,
            history_timeout_steps=self._history_budget,
            stall_steps=self._stall_steps, seek_idle_steps=self._seek_idle,
            stall_radius=self._stall_radius, gathered=gathered, finish_brake=p.finish_brake)

    def _backtrack_cap(self) -> int:
        """Return this back-track's cap on the reverse (:func:`backtrack_cap`)."""
        return backtrack_cap(self.params, self._unheard_backtracks)

    def _enter(self, mode: Mode, state: UnicycleState, scan) -> None:
        """Switch to ``mode`` and run its entry action."""
        if mode == Mode.BACKTRACK_BRAKE:
            self.counters.backtracks += 1
            self._unheard_backtracks += 1
            # Only the hybrid goes from HISTORY to a back-track: let its reverse
            # retrace the way it drove following its memory.
            self._retrace_steps = self.mode_steps if self.mode == Mode.HISTORY else 0
        elif mode == Mode.HISTORY and self.behaviour == HYBRID:
            self._history_budget = 0 if self.memory is None else history_bound(
                self.params, math.hypot(self.memory[0] - state.x, self.memory[1] - state.y))
        elif mode == Mode.SEEK:
            self._seek_best = math.inf
            self._seek_idle = 0
        elif mode == Mode.TURN:
            self._turn_side = self._choose_turn_side(scan)
            self._last_turn_step = self.step_count
            self._turn_target = wrap_angle(state.phi + self._turn_side * self.params.phi_b)
        self.mode = mode
        self.mode_steps = 0

    def _track_progress(self, connected: bool, r: float, gathered: bool) -> None:
        """Count the hybrid's SEEK steps near a gathered goal since r last fell enough."""
        if self.mode != Mode.SEEK or not connected:
            return
        if not gathered or r > self._stall_radius:
            self._seek_best, self._seek_idle = math.inf, 0      # not near: start over
        elif r < self._seek_best - self.params.stall_progress:
            self._seek_best, self._seek_idle = r, 0
        else:
            self._seek_idle += 1

    def _choose_turn_side(self, scan) -> float:
        p = self.params
        if p.turn_side == 'left':
            return 1.0
        if p.turn_side == 'right':
            return -1.0
        recent = self._last_turn_step is not None and \
            self.step_count - self._last_turn_step <= 5 * (p.b1 + p.b2)
        if recent or scan is None:
            return self._turn_side if recent else 1.0
        ranges = valid_ranges(scan[0], p.range_min, p.range_max)
        reach = p.range_max if math.isfinite(p.range_max) else p.avoidance.front_distance
        free = np.minimum(ranges, reach)
        angles = np.asarray(scan[1], dtype=float)
        left = float(free[angles > 0.0].sum())
        right = float(free[angles < 0.0].sum())
        return -1.0 if right > left else 1.0

    def _act(self, state: UnicycleState, goal) -> Tuple[float, float, bool]:
        """Return (speed command, heading change, avoidance allowed) for the mode."""
        p, lim, mode = self.params, self.params.limits, self.mode
        if mode in (Mode.SEEK, Mode.HISTORY):
            turn = wrap_angle(math.atan2(goal[1] - state.y, goal[0] - state.x) - state.phi)
            target = lim.v_max
            if self.behaviour == 'peer':
                distance = math.hypot(goal[0] - state.x, goal[1] - state.y)
                target = min(lim.v_max, p.peer_gain * distance)
            if p.slow_turns:
                target *= max(0.0, math.cos(turn))
            return speed_up(state.v, target, lim.accel, lim.decel, p.period), turn, True
        if mode == Mode.BACKTRACK:
            if state.v > 0.0:
                return speed_toward_zero(state.v, lim.decel, p.period), 0.0, True
            return max(state.v - lim.accel * p.period, lim.v_min), 0.0, False
        if mode == Mode.TURN:
            turn = wrap_angle(self._turn_target - state.phi)
            return speed_toward_zero(state.v, lim.decel, p.period), turn, False
        if mode == Mode.DETOUR:
            return speed_up(state.v, lim.v_max, lim.accel, lim.decel, p.period), 0.0, True
        # STARTUP, BRAKE, HALTED, WAIT, BACKTRACK_BRAKE, BACKTRACK_STOP,
        # HISTORY_HALTED: brake to rest with d and hold the heading.
        return speed_toward_zero(state.v, lim.decel, p.period), 0.0, True

    @property
    def arrived(self) -> bool:
        """Return True when the agent believes it has arrived and holds."""
        return self.mode in ARRIVED_MODES

    def memory_stale(self) -> bool:
        """Return True when the agent holds at a remembered point while cut off."""
        return self.mode == Mode.HISTORY_HALTED


__all__ = ['Agent', 'AgentParams', 'ARRIVED_MODES', 'backtrack_cap', 'BEHAVIOURS', 'Command',
           'Counters', 'history_bound', 'HYBRID', 'Mode', 'MODE_NAMES', 'PAPER_BEHAVIOURS',
           'RULE_HALT', 'Situation', 'next_mode', 'stall_steps', 'distance_to_stop']
