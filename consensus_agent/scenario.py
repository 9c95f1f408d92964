"""
Scenario data: the arena, the robots and every parameter of a run.

A :class:`Scenario` is what a validated scenario file becomes (see
:mod:`consensus_agent.scenario_loader`).  All values are held in canonical
units: lengths in the scenario's length unit (the paper's pixels; one pixel is
``metres_per_unit`` metres on a real robot), times in seconds, angles in
radians.  Counts of steps (``step_min``, ``b1``...) stay integers.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Optional, Tuple

Point = Tuple[float, float]
Polygon = Tuple[Point, ...]
#: The simulator node's models of a robot's base and driver (``robots.base``):
#: ideal (odometry in ``map``), patrolbot (rosaria2), beaglebone (the paper's lab robot).
BASE_MODELS = ('ideal', 'patrolbot', 'beaglebone')


@dataclass(frozen=True)
class Units:
    """How scenario lengths and steps map to SI units."""

    length: str = 'px'
    metres_per_unit: float = 0.001
    step_s: float = 0.2


@dataclass(frozen=True)
class Arena:
    """A rectangular arena bounded by four walls (the free interior)."""

    width: float
    height: float
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    contacts: str = 'solid'     # solid: bodies block each other; pass_through: robots overlap

    @property
    def interior_area(self) -> float:
        """Return the area of the free interior between the walls."""
        return (self.x_max - self.x_min) * (self.y_max - self.y_min)

    @property
    def wall_polygon(self) -> Polygon:
        """Return the interior boundary as a counter-clockwise polygon."""
        return ((self.x_min, self.y_min), (self.x_max, self.y_min),
                (self.x_max, self.y_max), (self.x_min, self.y_max))


@dataclass(frozen=True)
class MotionLimits:
    """Velocity and acceleration limits of a differential-drive base."""

    v_max: float            # length/s
    v_min: float            # length/s, <= 0 (reverse)
    accel: float            # length/s^2, the paper's a
    decel: float            # length/s^2, the paper's d
    omega_max: float        # rad/s


@dataclass(frozen=True)
class AvoidanceParams:
    """Laser obstacle avoidance rules of the paper's section 5."""

    halt_distance: float = 5.0
    front_distance: float = 150.0
    front_half_angle: float = math.radians(2.0)
    sector_width: float = math.radians(4.0)
    corridor_half_width: float = 5.0
    corridor_min_angle: float = math.radians(3.0)
    corridor_max_angle: float = math.radians(60.0)
    side_distance: float = 8.0
    side_min_angle: float = math.radians(61.0)
    side_max_angle: float = math.radians(90.0)
    min_turn: float = math.radians(1.0)
    max_turn: float = math.radians(30.0)
    #: What the distances above were given from: the robot's centre (the paper's
    #: reading) or its body edge.  The loader converts edge distances to centre
    #: ones (adding the radius), so the rules always compare ranges from the centre.
    reference: str = 'centre'
    #: Also avoid where the neighbours heard will be: their broadcast positions,
    #: extrapolated with their broadcast velocities, seen as discs (ours).
    neighbours: bool = False
    #: Room rule 1 (and the rear guard) keep beyond ``halt_distance`` at full
    #: speed, in proportion to the speed (ours; 0: the paper's rule).  A robot at
    #: speed halts earlier; one creeping into a tight group at the end does not.
    clearance: float = 0.0
    #: Room rule 1 (and the rear guard) keep at every speed, in robot radii
    #: (ours; 0: the paper's rule, whose reach at rest is exactly touching).
    #: The loader adds it to ``halt_distance``, so the rules see one distance.
    margin: float = 0.0
    #: A robot whose goal is behind it and whose turn toward it is blocked
    #: turns the other way round instead of holding its heading (ours; see
    #: :func:`consensus_agent.avoidance.avoid`).
    other_way: bool = False
    #: Rule 1 also guards the heading a turn leads to (ours; see
    #: :func:`consensus_agent.avoidance.avoid`).
    turn_guard: bool = False
    #: Rule 1 keeps turning the way it began, and no turn goes back the other
    #: way, until it has not fired for as long as braking from full speed
    #: takes (ours; see :func:`consensus_agent.avoidance.avoid`).
    commit_turn: bool = False
    #: Rules 2-4 look no farther than the goal: a reading beyond the distance to
    #: the consensus point (or the remembered one) cannot lie on the way there
    #: (ours; see :func:`consensus_agent.avoidance.avoid`).
    goal_bound: bool = False

    def from_edge(self, radius: float) -> 'AvoidanceParams':
        """Return these distances, given from the body edge, as centre ones (``edge``)."""
        return replace(self, halt_distance=self.halt_distance + radius,
                       front_distance=self.front_distance + radius,
                       corridor_half_width=self.corridor_half_width + radius,
                       side_distance=self.side_distance + radius, reference='edge')


@dataclass(frozen=True)
class LaserParams:
    """A planar laser scanner on the robot, facing forward."""

    beams: int = 181
    fov: float = math.pi
    range_max: float = 300.0
    range_min: float = 0.0
    #: Where the scanner sits in the body frame: x forward, y left (length), yaw (rad).
    mount: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: A second scanner of the same kind looking backward (a rear laser or sonar ring),
    #: which the rear guard of a reversing robot reads.
    rear: bool = False


@dataclass(frozen=True)
class ConsensusParams:
    """Parameters of the consensus behaviours (paper sections 2-4)."""

    ccr: float                          # consensus circle radius, length
    step_min: int                       # steps of broadcast only
    step_max: int                       # steps of a run
    b1: int                             # reverse steps of a back-track
    b2: int                             # forward steps after the turn
    phi_b: float                        # turn after backing up, rad
    processing_delay_s: float = 0.1     # tau_i
    peer_gain: float = 0.5              # 1/s, peer law: v = gain * r
    backtrack_max_steps: int = 20       # cap on reversing (loader: 4 * b1)
    turn_side: str = 'left'             # after a back-track: left, right, laser
    peer_timeout_s: float = 0.3         # a neighbour counts as heard this long
    history_timeout_s: float = 10.0     # history_backtrack: slack over the drive to memory
    finish_brake: bool = False          # ours: a brake in the circle ends at rest (see loader)
    slow_turns: bool = False            # ours: seek speed v_max * cos(heading error), >= 0
    backtrack_growth: float = 1.0       # ours: each back-track still unheard reverses longer


@dataclass(frozen=True)
class Robot:
    """One robot's start pose."""

    id: int         # noqa: A003 - 1-based robot id, as in /robot<id>/
    x: float
    y: float
    heading: float  # rad
    laser: bool = True      # it has a laser (and avoids obstacles)
    base: str = 'ideal'     # the simulator's base model (BASE_MODELS)


@dataclass(frozen=True)
class PaperReference:
    """What the paper reports for this scenario, if it is one of Table 1."""

    case: str = ''
    zones: float = 0.0
    time_s: Tuple[Tuple[str, Optional[float]], ...] = ()
    backtracks_last: Optional[int] = None

    def time_for(self, behaviour: str) -> Optional[float]:
        """Return the paper's consensus time for ``behaviour`` or None."""
        return dict(self.time_s).get(behaviour)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    name: str
    source: str                                  # file it was loaded from
    units: Units
    arena: Arena
    robots: Tuple[Robot, ...]
    robot_radius: float
    adjacency: Tuple[Tuple[int, ...], ...]       # A[i][j] = 1: i hears j
    link_delay_s: Tuple[Tuple[float, ...], ...]  # tau for link j -> i
    zones: Tuple[Polygon, ...]
    obstacles: Tuple[Polygon, ...]
    motion: MotionLimits
    consensus: ConsensusParams
    laser: LaserParams = field(default_factory=LaserParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    behaviour: str = 'backtracking'
    seed: int = 0
    description: str = ''
    paper: PaperReference = field(default_factory=PaperReference)

    @property
    def n(self) -> int:
        """Return the number of robots."""
        return len(self.robots)

    @property
    def step_s(self) -> float:
        """Return the control period T in seconds."""
        return self.units.step_s

    def neighbours(self, index: int) -> Tuple[int, ...]:
        """Zero-based indices j of the robots that robot ``index`` hears."""
        return tuple(j for j, a in enumerate(self.adjacency[index]) if a)
