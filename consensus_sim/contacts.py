"""
Physical contacts: robots, obstacles and walls are solid.

The contact rule (``arena.contacts: solid``, the default), for one step of
every robot at once:

1. Each robot's motion over the step is the exact unicycle arc of its
   (already limited) command: speed ramping linearly from v to v', turn rate
   omega held (:mod:`consensus_agent.model`).  Positions are written
   ``p_i(s)`` for the fraction ``s`` in [0, 1] of the step.
2. A robot is *moving into* a body (another robot's disc, an obstacle or a
   wall) at ``s`` when it touches it (gap at most ``TOUCH``) and its own
   velocity has a component toward the body.  A robot moving away from, or
   along, what it touches is not blocked: a touching pair can move apart.
3. Contacts are found on the swept motion, not at sampled positions:
   conservative advancement with a second-order bound on each gap (the gap
   cannot fall faster than its rate and the bounded curvature of the two
   arcs allow), so nothing tunnels through at any speed.
4. They are resolved in time order for all robots at once: at the earliest
   contact every robot that moves into a body stops there (its translation
   ends at ``p_i(s)``, its speed becomes zero; its heading still turns as
   commanded, which a disc may always do); the others go on, and the search
   continues from that instant with the stopped robots standing still.
   Contacts at the same instant are resolved together, so the result does
   not depend on the order of the robots.  Each robot stops at most once per
   step, so a step takes at most n rounds.
5. Nothing is pushed: a robot hit by another that moves into it keeps its own
   motion.  A blocked robot is free to turn and to drive away next step, so
   the rule cannot freeze robots for good; what they then command is the
   controller's business (the avoidance turns a halted robot away from what
   it touches).

``arena.contacts: pass_through`` keeps the old behaviour for comparisons: a
move that would put a robot's disc into a wall or an obstacle is refused (the
robot stays where it was, at rest), and robots pass through each other.

Contacts are counted as *events* the same way under both rules
(:class:`ContactLog`): an event is the start of an episode of a robot
against a body, i.e. the first of consecutive steps in which the robot is
blocked or clipped by that body (solid), or in which its step was refused or
two discs overlap (pass-through).  Each event records its kind (``robot``,
``obstacle`` or ``wall``), the moving robot (for two robots, the one that
closed in faster), that robot's behaviour mode, the step and the place.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence, Set, Tuple

from consensus_agent.geometry import polygon_edges
from consensus_sim import kernels
from consensus_sim.culling import BRUTE_FORCE_ROBOTS, grid_candidates
import numpy as np

#: Contact rules of ``arena.contacts``.
CONTACT_RULES = ('solid', 'pass_through')
#: The options of ours for solid robots (``consensus-batch run --safe``,
#: ``reproduce --safe``), chosen on arenas of their own and confirmed on the study's
#: (``docs/contacts.md``): a clearance of the halt rule at speed, a rear scanner for
#: the blind reversal of a back-track and a margin of a tenth of a radius at every
#: speed (at rest the paper's halt rule reaches exactly the touching distance) keep
#: them from touching; back-tracks that grow while nobody is heard take a robot out
#: of a zone it would otherwise circle in; rules 2-4 that look no farther than the
#: goal let the last robot into a group gathered beside an obstacle.  Scenario
#: fields and values.
SAFE_OPTIONS = (('avoidance.clearance', 2.0), ('laser.rear', True), ('avoidance.margin', 0.1),
                ('consensus.backtrack_growth', 2.0), ('avoidance.goal_bound', True))
#: Kinds of contact.
KINDS = ('robot', 'obstacle', 'wall')
#: Rounds of conservative advancement per search (a search that needs more
#: stops the pair where it is: conservative, and counted in ``fallbacks``).
MAX_ROUNDS = 400


def _touch(radius: float) -> float:
    """Return the gap (length) at or below which two bodies touch."""
    return 1e-9 * max(1.0, radius)


# --- the exact unicycle arc at any fraction of the step ---------------------------------------

def arc_positions(x0, y0, phi0, v0, v1, omega, period: float, s):
    """
    Return (x, y) at fraction ``s`` of the step of the exact unicycle arc.

    Arrays broadcast; the speed ramps from ``v0`` to ``v1`` over the whole
    period and the turn rate ``omega`` is held, as in
    :func:`consensus_agent.model.step` (whose closed form and small-omega
    series this evaluates at time ``s * period``).
    """
    tau = s * period
    u1 = (v1 - v0) / period
    wt = omega * tau
    small = np.abs(wt) < 1e-3
    c0, n0 = np.cos(phi0), np.sin(phi0)
    # Series in omega (as the model does near omega = 0).
    m0 = v0 * tau + u1 * tau * tau / 2.0
    m1 = v0 * tau * tau / 2.0 + u1 * tau ** 3 / 3.0
    m2 = v0 * tau ** 3 / 3.0 + u1 * tau ** 4 / 4.0
    w2 = omega * omega / 2.0
    dx_s = c0 * m0 - omega * n0 * m1 - w2 * c0 * m2
    dy_s = n0 * m0 + omega * c0 * m1 - w2 * n0 * m2
    # Closed form.
    with np.errstate(divide='ignore', invalid='ignore'):
        w = np.where(small, 1.0, omega)
        phi1 = phi0 + w * tau
        vt = v0 + u1 * tau
        mid = phi0 + 0.5 * w * tau
        sin_half = np.sin(0.5 * w * tau)
        dx_c = (vt * np.sin(phi1) - v0 * n0) / w - 2.0 * u1 * np.sin(mid) * sin_half / (w * w)
        dy_c = (-vt * np.cos(phi1) + v0 * c0) / w + 2.0 * u1 * np.cos(mid) * sin_half / (w * w)
    return x0 + np.where(small, dx_s, dx_c), y0 + np.where(small, dy_s, dy_c)


def arc_velocities(phi0, v0, v1, omega, period: float, s):
    """Return d(x, y)/ds at fraction ``s`` (length per step-fraction)."""
    tau = s * period
    v = v0 + (v1 - v0) * s
    phi = phi0 + omega * tau
    return period * v * np.cos(phi), period * v * np.sin(phi)


@dataclass
class Motion:
    """Every robot's motion over one step: start pose, speeds, turn rate, stop fraction."""

    x0: np.ndarray
    y0: np.ndarray
    phi0: np.ndarray
    v0: np.ndarray
    v1: np.ndarray
    omega: np.ndarray
    period: float
    stop: np.ndarray = None          # fraction at which the translation ends (1: never)

    def __post_init__(self):
        """Start with every robot moving the whole step."""
        if self.stop is None:
            self.stop = np.ones(len(self.x0))

    @classmethod
    def from_states(cls, states: np.ndarray, v_next: np.ndarray, omega_next: np.ndarray,
                    period: float) -> 'Motion':
        """Return the motion of (n, 5) start states under limited commands."""
        states = np.asarray(states, dtype=float)
        return cls(states[:, 0].copy(), states[:, 1].copy(), states[:, 2].copy(),
                   states[:, 3].copy(), np.asarray(v_next, dtype=float).copy(),
                   np.asarray(omega_next, dtype=float).copy(), period)

    def reach(self) -> np.ndarray:
        """Return how far each robot can get from its start within the step (length)."""
        return self.period * np.maximum(np.abs(self.v0), np.abs(self.v1))

    def curvature_bound(self) -> np.ndarray:
        """Return a bound on |d^2 p / ds^2| for each robot."""
        u1 = np.abs(self.v1 - self.v0) / self.period
        vmax = np.maximum(np.abs(self.v0), np.abs(self.v1))
        return self.period ** 2 * (u1 + vmax * np.abs(self.omega))

    def at(self, idx: np.ndarray, s: np.ndarray):
        """Return positions and velocities (per fraction) of robots ``idx`` at ``s``."""
        stop = self.stop[idx]
        frozen = s >= stop
        t = np.minimum(s, stop)
        x, y = arc_positions(self.x0[idx], self.y0[idx], self.phi0[idx], self.v0[idx],
                             self.v1[idx], self.omega[idx], self.period, t)
        vx, vy = arc_velocities(self.phi0[idx], self.v0[idx], self.v1[idx], self.omega[idx],
                                self.period, t)
        return x, y, np.where(frozen, 0.0, vx), np.where(frozen, 0.0, vy)


# --- gaps between a robot and another body ------------------------------------------------------

def _segment_gap(px, py, vx, vy, seg: np.ndarray, radius: float):
    """Return (gap, rate, normal x, normal y) of discs at p moving at v to segments."""
    x0, y0, x1, y1 = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    dx, dy = x1 - x0, y1 - y0
    t = np.clip(((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    cx, cy = x0 + t * dx - px, y0 + t * dy - py          # from the centre to the closest point
    dist = np.hypot(cx, cy)
    safe = np.where(dist > 0.0, dist, 1.0)
    nx, ny = cx / safe, cy / safe
    # The gap shrinks at the speed toward the closest point.
    return dist - radius, -(vx * nx + vy * ny), nx, ny


def _robot_gap(ax, ay, avx, avy, bx, by, bvx, bvy, radius: float):
    """Return (gap, rate, normal from a to b) of two discs of ``radius``."""
    rx, ry = bx - ax, by - ay
    dist = np.hypot(rx, ry)
    safe = np.where(dist > 0.0, dist, 1.0)
    nx, ny = rx / safe, ry / safe
    rate = (bvx - avx) * nx + (bvy - avy) * ny
    return dist - 2.0 * radius, rate, nx, ny


@dataclass
class Contact:
    """One robot blocked by a body in one step."""

    robot: int              # 0-based index of the robot that moved into the body
    kind: str               # robot, obstacle, wall
    other: int              # the other robot's index, the obstacle's, or the wall's edge
    s: float                # fraction of the step at which it stopped
    speed: float            # its speed toward the body at contact (length/s)


@dataclass
class StepContacts:
    """What the contact rule did in one step."""

    contacts: List[Contact] = field(default_factory=list)
    rounds: int = 0         # rounds of the time-ordered resolution
    fallbacks: int = 0      # searches that hit MAX_ROUNDS (stopped conservatively)


class ContactSolver:
    """The solid contact rule for the robots, obstacles and walls of a world."""

    def __init__(self, world, compiled: bool = None):
        """
        Take the walls, obstacles and robot radius of ``world`` (a :class:`World`).

        ``compiled``: search the pairs' first contacts with the compiled kernel
        (:func:`consensus_sim.kernels.first_contacts`, equal to the bit);
        default :func:`consensus_sim.kernels.use_compiled`.
        """
        self.compiled = kernels.use_compiled() if compiled is None else bool(compiled)
        if self.compiled:
            kernels.warm_up()
        scenario = world.scenario
        self.radius = float(world.radius)
        self.touch = _touch(self.radius)
        walls = polygon_edges(scenario.arena.wall_polygon)
        obstacles = [polygon_edges(p) for p in scenario.obstacles]
        self.segments = np.vstack([walls] + obstacles) if obstacles else walls
        self.kinds = ['wall'] * len(walls)
        self.owner = list(range(len(walls)))
        for k, edges in enumerate(obstacles):
            self.kinds += ['obstacle'] * len(edges)
            self.owner += [k] * len(edges)
        self.owner = np.array(self.owner, dtype=int)
        self.is_wall = np.array([k == 'wall' for k in self.kinds])
        self._pairs = {}
        # The edges' terms of the broad phase, (1, m) rows: x0, y0, dx, dy, dx^2 + dy^2.
        x0, y0, x1, y1 = (self.segments[:, c][None, :] for c in range(4))
        dx, dy = x1 - x0, y1 - y0
        self._edges = (x0, y0, dx, dy, dx * dx + dy * dy)
        #: The same terms as contiguous (m,) arrays, for the compiled broad phase.
        self._edge_terms = tuple(np.ascontiguousarray(a[0]) for a in self._edges)

    # -- broad phase -------------------------------------------------------------------------
    def _all_pairs(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return ``np.triu_indices(n, 1)``, made once per fleet size (read only)."""
        pairs = self._pairs.get(n)
        if pairs is None:
            pairs = np.triu_indices(n, k=1)
            for index in pairs:
                index.setflags(write=False)
            self._pairs[n] = pairs
        return pairs

    def _robot_pairs(self, motion: Motion) -> Tuple[np.ndarray, np.ndarray]:
        n = len(motion.x0)
        reach = motion.reach()
        if n < 2 or not reach.any():
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        i, j = self._all_pairs(n)
        if n > BRUTE_FORCE_ROBOTS:
            pos = np.column_stack([motion.x0, motion.y0])
            cell = 2.0 * self.radius + 2.0 * float(reach.max()) + self.touch
            i, j = grid_candidates(pos, pos, cell)
            keep = i < j
            i, j = i[keep], j[keep]
            order = np.lexsort((j, i))          # np.triu_indices' order, as below the grid
            i, j = i[order], j[order]
        d = np.hypot(motion.x0[i] - motion.x0[j], motion.y0[i] - motion.y0[j])
        near = (d <= 2.0 * self.radius + reach[i] + reach[j] + self.touch) & \
            ((reach[i] > 0.0) | (reach[j] > 0.0))
        return i[near], j[near]

    def _static_pairs(self, motion: Motion) -> Tuple[np.ndarray, np.ndarray]:
        reach = motion.reach()
        moving = np.nonzero(reach > 0.0)[0]
        if not len(moving):
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        px, py = motion.x0[moving][:, None], motion.y0[moving][:, None]
        x0, y0, dx, dy, length2 = self._edges
        t = np.clip(((px - x0) * dx + (py - y0) * dy) / length2, 0.0, 1.0)
        dist = np.hypot(x0 + t * dx - px, y0 + t * dy - py)
        rows, cols = np.nonzero(dist <= self.radius + reach[moving][:, None] + self.touch)
        return moving[rows], cols

    # -- narrow phase --------------------------------------------------------------------------
    def _gaps(self, motion, kind, a, b, s):
        """Return gap, rate and normal of pairs (a, b) at fractions s."""
        ax, ay, avx, avy = motion.at(a, s)
        if kind == 'robot':
            bx, by, bvx, bvy = motion.at(b, s)
            gap, rate, nx, ny = _robot_gap(ax, ay, avx, avy, bx, by, bvx, bvy, self.radius)
            return gap, rate, nx, ny, (avx, avy), (bvx, bvy)
        gap, rate, nx, ny = _segment_gap(ax, ay, avx, avy, self.segments[b], self.radius)
        return gap, rate, nx, ny, (avx, avy), None

    def _first_contacts(self, motion: Motion, kind: str, a: np.ndarray, b: np.ndarray,
                        start: float) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the first fraction >= ``start`` at which each pair is moving into contact.

        ``inf`` where the pair does not come into contact before the end of
        the step.  Conservative advancement: from a fraction s with gap g >= 0
        and rate g', the gap stays >= 0 for a step h with
        g + g' h - M h^2 / 2 >= 0, M bounding |g''| (the two arcs' curvature
        plus |relative velocity|^2 / distance); steps never cross a stop
        fraction, where a velocity jumps to zero.

        Returns (first contact fraction per pair; where to judge who moves into
        whom: the contact itself, or a little later for a pair that touches
        while its velocities are still zero; whether the search was forced:
        it could not go on, and the pair is stopped where it is).
        """
        m = len(a)
        out = np.full(m, np.inf)
        probe = np.full(m, np.inf)
        forced = np.zeros(m, dtype=bool)
        if not m:
            return out, probe, forced
        near = self.radius if kind == 'robot' else 0.5 * self.radius
        if self.compiled:               # the same search, pair by pair, compiled
            return kernels.first_contacts(kind == 'robot', a, b, start, motion, self.segments,
                                          self.radius, self.touch, near, MAX_ROUNDS)
        reach_a, curve_a = motion.reach()[a], motion.curvature_bound()[a]
        if kind == 'robot':
            reach_b, curve_b = motion.reach()[b], motion.curvature_bound()[b]
        stops = motion.stop
        s = np.full(m, float(start))
        active = np.ones(m, dtype=bool)
        touch = self.touch
        for _ in range(MAX_ROUNDS):
            idx = np.nonzero(active)[0]
            if not len(idx):
                break
            si = s[idx]
            gap, rate, _, _, _, _ = self._gaps(motion, kind, a[idx], b[idx], si)
            # Bounds on the rest of the step: a robot past its stop stands still.
            moving_a = si < stops[a[idx]]
            lipschitz = np.where(moving_a, reach_a[idx], 0.0)
            bend = np.where(moving_a, curve_a[idx], 0.0)
            if kind == 'robot':
                moving_b = si < stops[b[idx]]
                lipschitz = lipschitz + np.where(moving_b, reach_b[idx], 0.0)
                bend = bend + np.where(moving_b, curve_b[idx], 0.0)
            mm = bend + lipschitz * lipschitz / near
            approaching = rate < -1e-12 * max(1.0, self.radius)
            hit = (gap <= touch) & approaching
            out[idx[hit]] = si[hit]
            probe[idx[hit]] = si[hit]
            # Safe advance where no contact yet.
            g = np.maximum(gap, 0.0)
            with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
                h = np.where(mm > 0.0, (rate + np.sqrt(rate * rate + 2.0 * mm * g)) / mm,
                             np.where(rate < 0.0, g / -rate, np.inf))
            # Never step over a stop fraction (a velocity jumps there).
            ends = [stops[a[idx]]] + ([stops[b[idx]]] if kind == 'robot' else [])

            def clamp(nxt):
                for end in ends:
                    nxt = np.where((si < end) & (nxt > end), end, nxt)
                return np.minimum(nxt, 1.0)

            nxt = clamp(si + h)
            # In contact but not approaching yet (at rest, or moving along): look one
            # small step ahead, whose dip is at most the touch tolerance (|g''| <= M).
            # If the gap shrinks there, the robot is moving into the body now: stop
            # here, so that overlaps cannot creep in over many steps.  If it does not
            # (a pair moving apart, or sliding along), go on.
            touching = ~hit & (gap <= touch) & (lipschitz > 0.0) & (si < 1.0)
            if touching.any():
                q = np.nonzero(touching)[0]
                floor = np.ones(len(idx))
                with np.errstate(divide='ignore', invalid='ignore'):
                    floor[q] = np.sqrt(2.0 * touch / mm[q])
                floor = np.where(np.isfinite(floor), floor, 1.0)
                ahead = clamp(si + floor)[q]
                gap_ahead = self._gaps(motion, kind, a[idx[q]], b[idx[q]], ahead)[0]
                shrinks = gap_ahead < gap[q]
                hit[q[shrinks]] = True
                out[idx[q[shrinks]]] = si[q[shrinks]]
                probe[idx[q[shrinks]]] = ahead[shrinks]
                nxt[q] = np.where(shrinks, si[q], np.maximum(nxt[q], ahead))
            done = hit | (si >= 1.0) | (lipschitz == 0.0)     # nothing moves any more
            # A pair that cannot advance any more (h underflows) stops where it is.
            stuck = ~done & (nxt <= si)
            out[idx[stuck]] = si[stuck]
            probe[idx[stuck]] = si[stuck]
            forced[idx[stuck]] = True
            s[idx] = nxt
            active[idx[done | stuck]] = False
        else:
            left = np.nonzero(active)[0]
            out[left] = s[left]
            probe[left] = s[left]
            forced[left] = True
        return out, probe, forced

    def resolve(self, motion: Motion) -> StepContacts:
        """
        Apply the contact rule to ``motion`` in place (its ``stop`` fractions).

        Returns the contacts: every robot stopped, what stopped it and when.
        """
        result = StepContacts()
        if self.compiled:
            robot, static = kernels.broad_phase(motion.x0, motion.y0, motion.reach(),
                                                self._edge_terms, self.radius, self.touch)
            pairs = {'robot': robot, 'static': static}
        else:
            pairs = {'robot': self._robot_pairs(motion), 'static': self._static_pairs(motion)}
        if not len(pairs['robot'][0]) and not len(pairs['static'][0]):
            return result
        now = 0.0
        n = len(motion.x0)
        for _ in range(n + 1):
            result.rounds += 1
            first_r, probe_r, forced_r = self._first_contacts(motion, 'robot',
                                                              *pairs['robot'], now)
            first_s, probe_s, forced_s = self._first_contacts(motion, 'static',
                                                              *pairs['static'], now)
            earliest = min(first_r.min(initial=np.inf), first_s.min(initial=np.inf))
            if not math.isfinite(earliest):
                break
            tie = earliest + 1e-12
            result.fallbacks += int(forced_r[first_r <= tie].sum() +
                                    forced_s[first_s <= tie].sum())
            stopped = self._stop_movers(motion, pairs, (first_r, probe_r, forced_r),
                                        (first_s, probe_s, forced_s), earliest, tie, result)
            if not stopped:
                break
            now = earliest
        return result

    def _stop_movers(self, motion, pairs, robots, statics, earliest, tie, result) -> bool:
        """
        Stop every robot moving into a body at ``earliest``; return whether any stopped.

        A pair whose search was forced stops both its robots (conservative).
        """
        stopped = []
        eps = 0.5e-12 * max(1.0, self.radius)
        a, b = pairs['robot']
        first_r, probe_r, forced_r = robots
        first_s, probe_s, forced_s = statics
        k = np.nonzero(first_r <= tie)[0]
        if len(k):
            s = probe_r[k]
            _, _, nx, ny, (avx, avy), (bvx, bvy) = self._gaps(motion, 'robot', a[k], b[k], s)
            into_a = avx * nx + avy * ny          # a's speed toward b
            into_b = -(bvx * nx + bvy * ny)       # b's speed toward a
            for q in range(len(k)):
                for robot, other, speed in ((a[k[q]], b[k[q]], into_a[q]),
                                            (b[k[q]], a[k[q]], into_b[q])):
                    if speed > eps or forced_r[k[q]]:
                        stopped.append((int(robot), 'robot', int(other),
                                        float(speed) / motion.period))
        a, b = pairs['static']
        k = np.nonzero(first_s <= tie)[0]
        if len(k):
            s = probe_s[k]
            gap, rate, _, _, _, _ = self._gaps(motion, 'static', a[k], b[k], s)
            for q in range(len(k)):
                if -rate[q] <= eps and not forced_s[k[q]]:
                    continue
                seg = int(b[k[q]])
                stopped.append((int(a[k[q]]), self.kinds[seg], int(self.owner[seg]),
                                float(-rate[q]) / motion.period))
        changed = False
        seen = set()
        for robot, kind, other, speed in stopped:
            if motion.stop[robot] > earliest:
                motion.stop[robot] = earliest
                changed = True
            key = (robot, kind, other)
            if key not in seen:
                seen.add(key)
                result.contacts.append(Contact(robot, kind, other, earliest, speed))
        return changed


def apply_solid(solver: ContactSolver, states: np.ndarray, v_next: np.ndarray,
                omega_next: np.ndarray, proposed: np.ndarray,
                period: float) -> Tuple[np.ndarray, StepContacts, Motion]:
    """
    Return the states after one step under the solid rule, its contacts and motion.

    ``states`` (n, 5) are the states at the start of the step, ``v_next`` and
    ``omega_next`` the limited commands and ``proposed`` (n, 5) the exact end
    states without contacts (the model's step).  A robot that never stops
    ends exactly at its proposed state; a stopped one at its contact point,
    at rest, with the proposed heading and turn rate.
    """
    motion = Motion.from_states(states, v_next, omega_next, period)
    found = solver.resolve(motion)
    out = np.array(proposed, dtype=float, copy=True)
    stopped = np.nonzero(motion.stop < 1.0)[0]
    for c in found.contacts:
        if motion.stop[c.robot] >= 1.0:
            stopped = np.union1d(stopped, [c.robot])
    if len(stopped):
        x, y, _, _ = motion.at(stopped, motion.stop[stopped])
        out[stopped, 0] = x
        out[stopped, 1] = y
        out[stopped, 3] = 0.0
    return out, found, motion


def pass_through_contacts(solver: ContactSolver, obstacle_set, start: np.ndarray,
                          attempted: np.ndarray, final: np.ndarray, refused: np.ndarray,
                          robot_pairs: Set[Tuple[int, int]]) -> List[Contact]:
    """
    Return the contacts of a pass-through step, as :class:`Contact` records.

    ``refused`` marks the robots whose move to ``attempted`` would have put
    their disc into a wall or an obstacle (the body nearest to that position
    is the one hit), ``robot_pairs`` the pairs (i < j) whose discs overlap at
    the ``final`` positions; for each pair the robot that closed in faster is
    the mover.
    """
    out = []
    for i in np.nonzero(refused)[0]:
        m = len(solver.segments)
        gap, _, _, _ = _segment_gap(np.full(m, attempted[i, 0]), np.full(m, attempted[i, 1]),
                                    0.0, 0.0, solver.segments, solver.radius)
        inside = obstacle_set.contains(attempted[i:i + 1, 0:2])[0]
        seg = int(np.argmin(np.where(solver.is_wall, np.inf, gap))) if inside \
            else int(np.argmin(gap))
        out.append(Contact(int(i), solver.kinds[seg], int(solver.owner[seg]), 1.0,
                           abs(float(start[i, 3]))))
    for i, j in sorted(robot_pairs):
        n = final[j, 0:2] - final[i, 0:2]
        d = float(np.hypot(n[0], n[1]))
        n = n / d if d > 0.0 else np.array([1.0, 0.0])
        vi = start[i, 3] * np.array([math.cos(start[i, 2]), math.sin(start[i, 2])])
        vj = start[j, 3] * np.array([math.cos(start[j, 2]), math.sin(start[j, 2])])
        into_i, into_j = float(vi @ n), float(-(vj @ n))
        mover, other, speed = (i, j, into_i) if into_i >= into_j else (j, i, into_j)
        out.append(Contact(int(mover), 'robot', int(other), 1.0, speed))
    return out


def resolve_step(rule: str, solver: ContactSolver, world, blocked, robot_contacts,
                 states: np.ndarray, v_next: np.ndarray, omega_next: np.ndarray,
                 proposed: np.ndarray, period: float
                 ) -> Tuple[np.ndarray, List[Contact], Optional[Motion]]:
    """
    Return the states after a step under contact ``rule``, its contacts and motion.

    The one plant step of every simulator path: ``states`` (n, 5) at the
    start of the step, the limited commands, ``proposed`` (n, 5) the exact end
    states without contacts; ``blocked(positions)`` and
    ``robot_contacts(positions)`` are the world's (culled) static test and
    overlap search, used by the pass-through rule.  The motion (with the
    fraction at which each robot stopped) is returned under the solid rule,
    None under pass-through.
    """
    if rule == 'solid':
        final, found, motion = apply_solid(solver, states, v_next, omega_next, proposed,
                                           period)
        return final, found.contacts, motion
    final = np.array(proposed, dtype=float, copy=True)
    refused = blocked(final[:, 0:2].copy())
    if refused.any():
        final[refused, 0:2] = states[refused, 0:2]
        final[refused, 3] = 0.0
    pairs = robot_contacts(final[:, 0:2].copy())
    return final, pass_through_contacts(solver, world.obstacle_set, states, proposed, final,
                                        refused, pairs), None


# --- counting: events, with kind, mode and place ------------------------------------------------

@dataclass
class ContactEvent:
    """The start of an episode of a robot against a body."""

    step: int
    robot: int              # 0-based index of the moving robot
    kind: str
    other: int              # robot index, obstacle index, or wall edge
    mode: Optional[int]     # the moving robot's behaviour mode that step
    x: float
    y: float


class ContactLog:
    """Counts contacts as events: an episode counts once, on its first step."""

    def __init__(self, n: int):
        """Track ``n`` robots."""
        self.n = n
        self.events: List[ContactEvent] = []
        self.per_agent = [0] * n
        self._active: Set[Tuple] = set()

    @staticmethod
    def key(c: Contact) -> Tuple:
        """Return the episode a contact belongs to (a pair of robots counts once)."""
        if c.kind == 'robot':
            return ('robot', min(c.robot, c.other), max(c.robot, c.other))
        return (c.kind, c.robot, c.other)

    def update(self, step: int, contacts: Sequence[Contact], positions: np.ndarray,
               modes: Optional[Sequence[int]] = None) -> List[ContactEvent]:
        """Record this step's contacts; return the events that began."""
        best: Dict[Tuple, Contact] = {}
        for c in contacts:
            k = self.key(c)
            if k not in best or c.speed > best[k].speed:
                best[k] = c
        new = []
        for k, c in sorted(best.items(), key=lambda item: item[0]):
            if k in self._active:
                continue
            event = ContactEvent(step=step, robot=c.robot, kind=c.kind, other=c.other,
                                 mode=None if modes is None else int(modes[c.robot]),
                                 x=float(positions[c.robot, 0]),
                                 y=float(positions[c.robot, 1]))
            self.events.append(event)
            self.per_agent[c.robot] += 1
            if c.kind == 'robot':
                self.per_agent[c.other] += 1
            new.append(event)
        self._active = set(best)
        return new

    @property
    def count(self) -> int:
        """Return the number of events."""
        return len(self.events)

    @property
    def points(self) -> List[Tuple[float, float]]:
        """Return where the events happened."""
        return [(e.x, e.y) for e in self.events]

    def breakdown(self, mode_names: Sequence[str]) -> Dict[str, Dict[str, int]]:
        """Return the events counted by kind and by the moving robot's mode."""
        by_kind = dict.fromkeys(KINDS, 0)
        by_state: Dict[str, int] = {}
        for e in self.events:
            by_kind[e.kind] += 1
            name = mode_names[e.mode] if e.mode is not None else 'unknown'
            by_state[name] = by_state.get(name, 0) + 1
        return {'by_kind': by_kind, 'by_state': dict(sorted(by_state.items()))}


__all__ = ['apply_solid', 'arc_positions', 'arc_velocities', 'Contact', 'CONTACT_RULES',
           'SAFE_OPTIONS',
           'ContactEvent', 'ContactLog', 'ContactSolver', 'KINDS', 'MAX_ROUNDS', 'Motion',
           'pass_through_contacts', 'resolve_step', 'StepContacts']
