"""
The ROS 2 side of the boundary: QoS, units, frames, topics and messages.

The algorithm core works in scenario units (the paper's pixels, seconds,
radians); every topic carries SI units and REP-103 conventions (metres, m/s,
radians, x forward and angles counter-clockwise).  :class:`UnitScale` converts
at the boundary, in both directions, with the scenario's
``units.metres_per_unit`` (0.001 for the paper's arena: 1 px = 1 mm).

Frames: the world frame is ``map``; robot i's odometry has the child frame
``robot<i>/base_link`` and its laser the frame ``robot<i>/base_laser``.

Topics (relative names resolve in the node's namespace ``/robot<i>``):

==========================  ===============================  =====================
``odom``                    nav_msgs/Odometry                reliable, depth 10
``scan``                    sensor_msgs/LaserScan            sensor data (best effort)
``cmd_vel``                 geometry_msgs/Twist (or Stamped)  reliable, depth 10
``consensus/pose``          geometry_msgs/PoseStamped        reliable, depth 10
``consensus/twist``         geometry_msgs/TwistStamped       reliable, depth 10
``consensus/status``        diagnostic_msgs/DiagnosticStatus reliable, depth 10
``/clock``                  rosgraph_msgs/Clock              reliable, depth 10
``/arena/markers``          visualization_msgs/MarkerArray   transient local, depth 1
==========================  ===============================  =====================

A broadcast (``consensus/pose``) is stamped with the sender's sample time,
so receivers apply the link delay to it.  The status is a
``DiagnosticStatus`` whose ``message`` is the behaviour mode's name and whose
``values`` carry the step, the time, r, the neighbours heard and the tallies
(see :data:`STATUS_KEYS`); the simulator node records its runs from it.

Also here: the executor factory and :class:`ShutdownRequest`, which replaces
rclpy's signal handlers so that a node can still publish a last zero
``cmd_vel`` after SIGINT or SIGTERM.
"""

import array
import math
import os
import signal
import sys
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from consensus_agent.model import UnicycleState
from consensus_agent.scenario import Scenario
from consensus_agent.scenario_loader import load_scenario, ScenarioError
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

# --------------------------------------------------------------------------- names

PACKAGE = 'consensus_agent'
WORLD_FRAME = 'map'
ODOM_TOPIC = 'odom'
SCAN_TOPIC = 'scan'
CMD_VEL_TOPIC = 'cmd_vel'
POSE_TOPIC = 'consensus/pose'
TWIST_TOPIC = 'consensus/twist'
STATUS_TOPIC = 'consensus/status'
CLOCK_TOPIC = '/clock'
MARKERS_TOPIC = '/arena/markers'
#: Where robot ``{id}`` broadcasts its pose; agents subscribe to it per neighbour.
PEER_POSE_TOPIC = '/robot{id}/consensus/pose'

#: Keys of the ``values`` of a status message, in the order they are written.
STATUS_KEYS = ('id', 'behaviour', 'step', 'stamp_ns', 't', 'r', 'heard', 'neighbours',
               'backtracks', 'disconnected_steps', 'dropped_in_zone', 'rejected',
               'peer_rejected', 'link_dropped', 'untrusted', 'untrusted_dropped',
               'path_length', 'v', 'omega', 'rule', 'missed_periods', 'lockstep', 'ready',
               'hold')


class ConfigError(Exception):
    """A node's parameter or scenario is unusable; its ``main`` exits with status 2."""


class ConfiguredNode(Node):
    """
    A node that declares its parameters and builds its endpoints in ``_setup()``.

    A :class:`ConfigError` raised there is logged as one error line, the
    half-built node is destroyed and the error propagates: a node never runs
    on a half-valid configuration.
    """

    def __init__(self, node_name: str, **kwargs):
        """Create node ``node_name`` (keywords as :class:`rclpy.node.Node`) and set it up."""
        super().__init__(node_name, **kwargs)
        try:
            self._setup()
        except ConfigError as exc:
            self.get_logger().error(str(exc))
            self.destroy_node()
            raise

    def _setup(self) -> None:
        raise NotImplementedError

    def declare_scenario(self, default: str, description: str) -> Scenario:
        """
        Declare the read-only ``scenario`` parameter and load it; return the scenario.

        Sets ``self.scenario`` and ``self.scale`` (its :class:`UnitScale`); a
        scenario that does not load is a :class:`ConfigError` naming the
        parameter, the file and the field.
        """
        name = declare_typed(self, 'scenario', default, description, read_only=True)
        try:
            self.scenario = load_scenario(name)
        except ScenarioError as exc:
            raise ConfigError("parameter 'scenario': %s" % exc) from None
        self.scale = UnitScale.from_scenario(self.scenario)
        return self.scenario


def run_node_main(program: str, args, make_node, stop=None, finish=None,
                  done=None) -> int:
    """
    Run one node as the ``main`` of ``program``; return the exit status.

    Security is checked first (exit 2 when asked for but not enforceable),
    rclpy's own signal handlers stay out (a last zero ``cmd_vel`` must go
    out first: :class:`ShutdownRequest`), ``make_node()`` builds the node (a
    :class:`ConfigError` exits 2), and the node spins on its ``executor``
    until a signal, the context's shutdown or ``done(node)``.  On the way
    out ``stop(node, request)`` runs before the executor shuts down and
    ``finish(node, request)`` after it; then the node is destroyed.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    if refuse_insecure(program, args):
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    request = ShutdownRequest().install()
    node = None
    executor = None
    try:
        try:
            node = make_node()
        except ConfigError:
            return 2
        executor = make_executor(node.executor_kind, context)
        executor.add_node(node)
        spin_until_shutdown(executor, request, context,
                            done=(lambda: done(node)) if done else (lambda: False))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None and stop is not None:
            stop(node, request)
        if executor is not None:
            executor.shutdown()
        if node is not None:
            if finish is not None:
                finish(node, request)
            node.destroy_node()
        request.restore()
        rclpy.try_shutdown()
    return 0


def declare_typed(node, name: str, default, description: str, read_only: bool = False,
                  low: Optional[float] = None, high: Optional[float] = None,
                  constraints: str = ''):
    """
    Declare parameter ``name`` on ``node``, typed by ``default``; return its value.

    With ``low``/``high`` the descriptor carries the integer or floating-point
    range (which rclpy enforces).  A value of the wrong type or out of range
    becomes a :class:`ConfigError` naming the parameter and what was expected.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     additional_constraints=constraints)
    if low is not None:
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError('parameter %r: a range needs a number default' % name)
        if isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                     step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as exc:
        kind = Parameter.Type.from_parameter_value(default).name.lower().replace('_', ' ')
        raise ConfigError('parameter %r: expected a %s like %r (%s)' % (
            name, kind, default, exc)) from None
    except InvalidParameterValueException as exc:
        raise ConfigError('parameter %r: outside [%s, %s] (%s)' % (
            name, low, high, exc)) from None
    except ParameterException as exc:
        raise ConfigError('parameter %r: %s' % (name, exc)) from None


def robot_namespace(robot_id: int) -> str:
    """Return the namespace of robot ``robot_id``: ``/robot<id>``."""
    return '/robot%d' % int(robot_id)


def base_frame(robot_id: int) -> str:
    """Return the body frame of robot ``robot_id`` (odometry child frame)."""
    return 'robot%d/base_link' % int(robot_id)


def laser_frame(robot_id: int) -> str:
    """Return the laser frame of robot ``robot_id``."""
    return 'robot%d/base_laser' % int(robot_id)


def robot_topic(robot_id: int, name: str) -> str:
    """Return the absolute name of topic ``name`` of robot ``robot_id``."""
    return '%s/%s' % (robot_namespace(robot_id), name)


# --------------------------------------------------------------------------- QoS

#: Commands, odometry, broadcasts and status: reliable, keep last 10.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Laser scans, on both ends (a reliable reader never hears a best-effort writer).
SENSOR_QOS = qos_profile_sensor_data
#: What a late subscriber (RViz) must still get: the arena markers.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The simulator's /clock (rclpy's time source reads it best effort, depth 1).
CLOCK_QOS = STATE_QOS


# --------------------------------------------------------------------------- units


class UnitScale:
    """Scenario length units <-> metres: ``metres = units * metres_per_unit``."""

    def __init__(self, metres_per_unit: float):
        """Convert with ``metres_per_unit`` metres per scenario length unit."""
        metres_per_unit = float(metres_per_unit)
        if not (math.isfinite(metres_per_unit) and metres_per_unit > 0.0):
            raise ValueError('metres_per_unit must be finite and > 0, got %r'
                             % metres_per_unit)
        self.metres_per_unit = metres_per_unit

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> 'UnitScale':
        """Return the scale of ``scenario``."""
        return cls(scenario.units.metres_per_unit)

    def to_si(self, value: float) -> float:
        """Return a length (or speed, acceleration) in metres."""
        return float(value) * self.metres_per_unit

    def from_si(self, metres: float) -> float:
        """Return a length in metres in scenario units."""
        return float(metres) / self.metres_per_unit

    def array_to_si(self, values) -> np.ndarray:
        """Return an array of lengths in metres."""
        return np.asarray(values, dtype=float) * self.metres_per_unit

    def array_from_si(self, values) -> np.ndarray:
        """Return an array of lengths in metres in scenario units."""
        return np.asarray(values, dtype=float) / self.metres_per_unit


# --------------------------------------------------------------------------- time

def time_msg(nanoseconds: int) -> Time:
    """Return a builtin_interfaces/Time for ``nanoseconds``."""
    nanoseconds = int(nanoseconds)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def seconds_to_ns(seconds: float) -> int:
    """Return ``seconds`` rounded to integer nanoseconds."""
    return int(round(float(seconds) * 1e9))


def ns_to_seconds(nanoseconds: int) -> float:
    """Return integer nanoseconds in seconds."""
    return int(nanoseconds) * 1e-9


# --------------------------------------------------------------------------- angles

def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Return the quaternion of a rotation by ``yaw`` about z."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def quaternion_to_yaw(q: Quaternion) -> float:
    """Return the yaw (rotation about z) of a quaternion, in [-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def all_finite(values: Iterable[float]) -> bool:
    """Return True when every value is a finite number."""
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


# --------------------------------------------------------------------------- odometry

def odometry_msg(state: UnicycleState, stamp: int, scale: UnitScale, robot_id: int,
                 frame_id: str = WORLD_FRAME) -> Odometry:
    """
    Return the Odometry of a core state (scenario units) stamped ``stamp`` ns.

    Pose in ``frame_id``; twist in the body frame ``robot<i>/base_link``
    (REP 105): linear.x = v, angular.z = omega.
    """
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.child_frame_id = base_frame(robot_id)
    return update_odometry(msg, state, stamp, scale)


def update_odometry(msg: Odometry, state: UnicycleState, stamp: int,
                    scale: UnitScale) -> Odometry:
    """Set the stamp, pose and twist of an Odometry in place (cheaper than a new one)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
    position, orientation = msg.pose.pose.position, msg.pose.pose.orientation
    position.x = scale.to_si(state.x)
    position.y = scale.to_si(state.y)
    half = 0.5 * float(state.phi)
    orientation.z = math.sin(half)
    orientation.w = math.cos(half)
    msg.twist.twist.linear.x = scale.to_si(state.v)
    msg.twist.twist.angular.z = float(state.omega)
    return msg


def state_from_odometry(msg: Odometry, scale: UnitScale) -> Optional[UnicycleState]:
    """Return the core state (scenario units) of an Odometry, or None if not finite."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    if not all_finite((p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z)):
        return None
    if q.x == 0.0 and q.y == 0.0 and q.z == 0.0 and q.w == 0.0:
        return None
    return UnicycleState(scale.from_si(p.x), scale.from_si(p.y), quaternion_to_yaw(q),
                         scale.from_si(tw.linear.x), float(tw.angular.z))


# --------------------------------------------------------------------------- laser

def laserscan_msg(ranges: Sequence[float], angle_min: float, angle_increment: float,
                  range_min: float, range_max: float, stamp: int, scale: UnitScale,
                  robot_id: int, scan_time: float = 0.0) -> LaserScan:
    """
    Return a LaserScan of ranges in scenario units (``inf``: no return).

    Ranges, range_min and range_max are converted to metres.
    """
    msg = LaserScan()
    msg.header.frame_id = laser_frame(robot_id)
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + angle_increment * (len(ranges) - 1))
    msg.time_increment = 0.0
    msg.scan_time = float(scan_time)
    msg.range_min = scale.to_si(range_min)
    msg.range_max = scale.to_si(range_max) if math.isfinite(range_max) else math.inf
    return update_scan(msg, ranges, stamp, scale)


def update_scan(msg: LaserScan, ranges: Sequence[float], stamp: int,
                scale: UnitScale) -> LaserScan:
    """Set the stamp and ranges of a LaserScan in place, from an ``array.array('f')``."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
    msg.ranges = array.array('f', scale.array_to_si(ranges).tolist())
    return msg


def scan_from_msg(msg: LaserScan, scale: UnitScale, flipped: bool = False,
                  expected_angles: Optional[np.ndarray] = None
                  ) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """
    Return (ranges in scenario units, beam angles) of a LaserScan, or None.

    Readings may be ``inf`` (no return), NaN or negative (a driver's "ignore":
    rosaria2 writes -1); the core treats all of those as no reading.  Returns
    None when the geometry (angles, increment) is not finite or has no beams.
    ``flipped``: the scanner is mounted upside down, so a beam listed at
    angle a looks at -a.

    The message's angle fields are float32.  When they agree to float32
    precision with ``expected_angles`` (the scenario's beam angles, float64)
    those are used, so that a simulated scan reaches the core with the
    simulator's exact beam geometry.
    """
    if not all_finite((msg.angle_min, msg.angle_increment)) or len(msg.ranges) == 0:
        return None
    ranges = scale.array_from_si(np.asarray(msg.ranges, dtype=float))
    count = len(ranges)
    if expected_angles is not None and len(expected_angles) == count and count > 1 and \
            abs(msg.angle_min - expected_angles[0]) <= 1e-6 and \
            abs(msg.angle_increment - (expected_angles[1] - expected_angles[0])) <= 1e-6:
        angles = np.array(expected_angles, dtype=float)
    else:
        angles = msg.angle_min + msg.angle_increment * np.arange(count, dtype=float)
    if flipped:
        angles = -angles
    return ranges, angles


# --------------------------------------------------------------------------- twist

def twist_msg(v: float, omega: float, scale: UnitScale) -> Twist:
    """Return the Twist of a core command (v in scenario units/s, omega rad/s)."""
    msg = Twist()
    msg.linear.x = scale.to_si(v)
    msg.angular.z = float(omega)
    return msg


def twist_stamped_msg(v: float, omega: float, scale: UnitScale, stamp: int,
                      frame_id: str) -> TwistStamped:
    """Return a TwistStamped of a core command, stamped ``stamp`` ns."""
    msg = TwistStamped()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.twist = twist_msg(v, omega, scale)
    return msg


def velocity_from_twist(msg: Twist, scale: UnitScale) -> Optional[Tuple[float, float]]:
    """Return (v in scenario units/s, omega) of a Twist, or None if not finite."""
    if not all_finite((msg.linear.x, msg.angular.z)):
        return None
    return scale.from_si(msg.linear.x), float(msg.angular.z)


# --------------------------------------------------------------------------- broadcasts

def pose_stamped_msg(x: float, y: float, phi: float, stamp: int, scale: UnitScale,
                     frame_id: str = WORLD_FRAME) -> PoseStamped:
    """Return the broadcast of a position in scenario units, stamped ``stamp`` ns."""
    msg = PoseStamped()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(x=scale.to_si(x), y=scale.to_si(y), z=0.0)
    msg.pose.orientation = yaw_to_quaternion(phi)
    return msg


def update_pose_stamped(msg: PoseStamped, x: float, y: float, phi: float, stamp: int,
                        scale: UnitScale) -> PoseStamped:
    """Set the stamp and pose of a broadcast in place (cheaper than a new one)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
    position, orientation = msg.pose.position, msg.pose.orientation
    position.x = scale.to_si(x)
    position.y = scale.to_si(y)
    half = 0.5 * float(phi)
    orientation.z = math.sin(half)
    orientation.w = math.cos(half)
    return msg


def position_from_pose(msg: PoseStamped, scale: UnitScale) -> Optional[Tuple[float, float]]:
    """Return (x, y) in scenario units of a broadcast, or None if not finite."""
    p = msg.pose.position
    if not all_finite((p.x, p.y)):
        return None
    return scale.from_si(p.x), scale.from_si(p.y)


# --------------------------------------------------------------------------- status

def status_msg(name: str, hardware_id: str, message: str, values: Mapping[str, object],
               level: bytes = DiagnosticStatus.OK) -> DiagnosticStatus:
    """Return a DiagnosticStatus with ``values`` as key/value strings."""
    msg = DiagnosticStatus()
    msg.level = level
    msg.name = name
    msg.hardware_id = hardware_id
    msg.message = message
    msg.values = [KeyValue(key=str(k), value=format_value(v)) for k, v in values.items()]
    return msg


def update_status(msg: DiagnosticStatus, message: str, values: Mapping[str, object],
                  level: bytes = DiagnosticStatus.OK) -> DiagnosticStatus:
    """Set the level, message and values of a status in place (its keys reused)."""
    msg.level = level
    msg.message = message
    pairs = msg.values
    if len(pairs) == len(values) and all(kv.key == k for kv, k in zip(pairs, values)):
        for kv, value in zip(pairs, values.values()):
            kv.value = format_value(value)
    else:
        msg.values = [KeyValue(key=str(k), value=format_value(v)) for k, v in values.items()]
    return msg


def format_value(value) -> str:
    """Return a status value as text: ids comma-separated, floats round-trip."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return ','.join(str(v) for v in value)
    return str(value)


def status_values(msg: DiagnosticStatus) -> Dict[str, str]:
    """Return the values of a status as a dict."""
    return {kv.key: kv.value for kv in msg.values}


def compact_ids(ids) -> str:
    """Return ids as ranges, e.g. ``1-3,7`` for 1, 2, 3, 7."""
    parts, run = [], []
    for i in sorted(ids) + [None]:
        if run and i is not None and i == run[-1] + 1:
            run.append(i)
            continue
        if run:
            parts.append('%d-%d' % (run[0], run[-1]) if len(run) > 1 else str(run[0]))
        run = [i]
    return ','.join(parts)


def parse_ids(text: str) -> Tuple[int, ...]:
    """Return the ids of a comma-separated list such as ``'2,4,6'`` ('' is none)."""
    return tuple(int(part) for part in text.split(',') if part.strip())


# --------------------------------------------------------------------------- markers

OBSTACLE_RGBA = (0.25, 0.25, 0.25, 1.0)
ZONE_RGBA = (0.75, 0.75, 0.75, 0.5)
WALL_RGBA = (0.1, 0.1, 0.1, 1.0)
ROBOT_RGBA = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17),
              (0.84, 0.15, 0.16), (0.58, 0.4, 0.74), (0.55, 0.34, 0.29),
              (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))


def _marker(ns: str, ident: int, kind: int, rgba, stamp: int) -> Marker:
    m = Marker()
    m.header.frame_id = WORLD_FRAME
    m.header.stamp = time_msg(stamp)
    m.ns = ns
    m.id = int(ident)
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color.r, m.color.g, m.color.b = (float(c) for c in rgba[:3])
    m.color.a = float(rgba[3]) if len(rgba) > 3 else 1.0
    return m


def _fan(polygon, scale: UnitScale, z: float) -> List[Point]:
    """Triangulate a polygon as a fan from its first vertex (exact when convex)."""
    pts = [Point(x=scale.to_si(x), y=scale.to_si(y), z=z) for x, y in polygon]
    out = []
    for k in range(1, len(pts) - 1):
        out += [pts[0], pts[k], pts[k + 1]]
    return out


def arena_markers(scenario: Scenario, scale: UnitScale, poses: np.ndarray,
                  stamp: int) -> MarkerArray:
    """
    Return the arena as markers in ``map``, metres.

    Walls (line strip), obstacles (dark grey) and no-comm zones (light grey,
    translucent) as triangle lists (fans: exact for the convex polygons of
    the shipped scenarios), and each robot, at ``poses`` (n, 3) in scenario
    units, as a cylinder of its radius with an arrow for its heading.
    """
    out = MarkerArray()
    walls = _marker('walls', 0, Marker.LINE_STRIP, WALL_RGBA, stamp)
    walls.scale.x = scale.to_si(2.0)
    ring = list(scenario.arena.wall_polygon) + [scenario.arena.wall_polygon[0]]
    walls.points = [Point(x=scale.to_si(x), y=scale.to_si(y), z=0.0) for x, y in ring]
    out.markers.append(walls)
    for k, polygon in enumerate(scenario.obstacles):
        m = _marker('obstacles', k, Marker.TRIANGLE_LIST, OBSTACLE_RGBA, stamp)
        m.points = _fan(polygon, scale, 0.0)
        out.markers.append(m)
    for k, polygon in enumerate(scenario.zones):
        m = _marker('no_comm_zones', k, Marker.TRIANGLE_LIST, ZONE_RGBA, stamp)
        m.points = _fan(polygon, scale, -0.001)
        out.markers.append(m)
    radius = scale.to_si(scenario.robot_radius)
    for i, robot in enumerate(scenario.robots):
        x, y, phi = (float(v) for v in poses[i])
        rgb = ROBOT_RGBA[i % len(ROBOT_RGBA)]
        body = _marker('robots', robot.id, Marker.CYLINDER, rgb, stamp)
        body.pose.position = Point(x=scale.to_si(x), y=scale.to_si(y), z=radius / 2.0)
        body.scale.x = body.scale.y = 2.0 * radius
        body.scale.z = radius
        heading = _marker('headings', robot.id, Marker.ARROW, rgb, stamp)
        heading.pose.position = Point(x=scale.to_si(x), y=scale.to_si(y), z=radius)
        heading.pose.orientation = yaw_to_quaternion(phi)
        heading.scale.x, heading.scale.y, heading.scale.z = 3.0 * radius, radius / 2.0, \
            radius / 2.0
        out.markers += [body, heading]
    return out


# --------------------------------------------------------------------------- executors

EXECUTORS = ('events', 'single')


def make_executor(kind: str = 'events', context=None) -> Executor:
    """
    Return an executor: ``events`` (rclpy.experimental.EventsExecutor) or ``single``.

    The EventsExecutor needs about half the CPU of the SingleThreadedExecutor
    for the same traffic (measured here); ``single`` is the conservative choice.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError('unknown executor %r; expected one of %s' % (kind, ', '.join(EXECUTORS)))


# --------------------------------------------------------------------------- signals


class ShutdownRequest:
    """
    SIGINT/SIGTERM handling for nodes that must stop their robot on the way out.

    Use with ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``:
    rclpy's own handler would shut the context down at once, so that a last
    zero ``cmd_vel`` published afterwards is lost.  This handler only records
    the request; the spin loop (:func:`spin_until_shutdown`) sees it within
    one spin timeout, the caller publishes zero and then shuts rclpy down.  A
    second signal while stopping restores the default action, so a third one
    ends the process at once.
    """

    def __init__(self):
        """Record no request yet; call :meth:`install` to take the signals."""
        self.signal_number: Optional[int] = None
        self._previous = {}

    @property
    def requested(self) -> bool:
        """Return True once a signal has asked for shutdown."""
        return self.signal_number is not None

    @property
    def signal_name(self) -> str:
        """Return the name of the signal received, or ''."""
        return signal.Signals(self.signal_number).name if self.requested else ''

    def install(self, signals=(signal.SIGINT, signal.SIGTERM)) -> 'ShutdownRequest':
        """Install the handler for ``signals`` (main thread only); return self."""
        for sig in signals:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        """Put the previous handlers back."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.requested:
            signal.signal(signum, signal.SIG_DFL)
            return
        self.signal_number = signum


# --------------------------------------------------------------------------- security

#: The files of an SROS2 enclave (``ros2 security create_enclave``).
ENCLAVE_FILES = ('cert.pem', 'key.pem', 'governance.p7s', 'permissions.p7s',
                 'identity_ca.cert.pem', 'permissions_ca.cert.pem')


def _enclave_from_args(args: Optional[Sequence[str]]) -> str:
    """Return the enclave given with ``--enclave``/``-e`` after ``--ros-args``, or ''."""
    argv = list(sys.argv if args is None else args)
    inside = False
    for k, arg in enumerate(argv):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('--enclave', '-e') and k + 1 < len(argv):
            return argv[k + 1]
    return ''


def _probe_enforced(args: Optional[Sequence[str]]) -> str:
    """
    Create a node in a private context with the strategy forced to Enforce.

    Return '' when that works (the middleware enforces security), else why not.
    """
    import rclpy
    from rclpy.context import Context

    saved = os.environ.get('ROS_SECURITY_STRATEGY')
    os.environ['ROS_SECURITY_STRATEGY'] = 'Enforce'
    context = Context()
    try:
        rclpy.init(args=args, context=context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        node = rclpy.create_node('security_probe', context=context,
                                 start_parameter_services=False, enable_rosout=False)
        node.destroy_node()
        return ''
    except Exception as exc:   # rcl raises RCLError or RuntimeError, by version
        return 'the middleware cannot enforce it (%s)' % ' '.join(
            str(exc).split()).split(', at ')[0][:200]
    finally:
        try:
            context.try_shutdown()
        except Exception:
            pass
        if saved is None:
            os.environ.pop('ROS_SECURITY_STRATEGY', None)
        else:
            os.environ['ROS_SECURITY_STRATEGY'] = saved


def security_problem(args: Optional[Sequence[str]] = None, probe: bool = True) -> str:
    """
    Return why DDS security, when asked for, cannot be enforced ('' if fine or off).

    With ``ROS_SECURITY_ENABLE=true`` a node must run secured or not at all:
    the strategy must be Enforce or Permissive, the keystore
    (``ROS_SECURITY_KEYSTORE``) and the enclave (``ROS_SECURITY_ENCLAVE_OVERRIDE``,
    else ``--ros-args --enclave``, else ``/``) must exist with every file,
    and a probe node created in a private context with the strategy forced to
    Enforce must come up (the PyPI Fast DDS lacks the security plugins, so it
    does not).  Permissive alone would run in plaintext when any of that is
    missing; this check refuses instead.
    """
    if os.environ.get('ROS_SECURITY_ENABLE', '').strip().lower() != 'true':
        return ''
    strategy = os.environ.get('ROS_SECURITY_STRATEGY', '')
    if strategy not in ('', 'Enforce', 'Permissive'):
        return 'ROS_SECURITY_STRATEGY=%r is neither Enforce nor Permissive' % strategy
    keystore = os.environ.get('ROS_SECURITY_KEYSTORE', '')
    if not keystore:
        return 'ROS_SECURITY_KEYSTORE is not set'
    if not os.path.isdir(keystore):
        return 'the keystore %s does not exist' % keystore
    enclave = os.environ.get('ROS_SECURITY_ENCLAVE_OVERRIDE') or \
        _enclave_from_args(args) or '/'
    directory = os.path.join(keystore, 'enclaves', enclave.strip('/'))
    missing = [name for name in ENCLAVE_FILES
               if not os.path.isfile(os.path.join(directory, name))]
    if missing:
        return 'enclave %s: %s missing in %s' % (enclave, ', '.join(missing), directory)
    if probe:
        return _probe_enforced(args)
    return ''


def refuse_insecure(program: str, args: Optional[Sequence[str]] = None) -> bool:
    """Print an error and return True when security is asked for but cannot be enforced."""
    problem = security_problem(args)
    if problem:
        print('%s: error: DDS security requested (ROS_SECURITY_ENABLE=true) but %s; '
              'refusing to start rather than run in plaintext' % (program, problem),
              file=sys.stderr, flush=True)
    return bool(problem)


def spin_until_shutdown(executor: Executor, request: ShutdownRequest, context,
                        done=lambda: False, timeout_sec: float = 0.1) -> None:
    """Spin ``executor`` until a signal, the context's shutdown or ``done()``."""
    while not request.requested and context.ok() and not done():
        executor.spin_once(timeout_sec=timeout_sec)


__all__ = [
    'CLOCK_QOS', 'CLOCK_TOPIC', 'CMD_VEL_TOPIC', 'compact_ids', 'declare_typed', 'EXECUTORS',
    'LATCHED_QOS',
    'MARKERS_TOPIC', 'ODOM_TOPIC', 'PEER_POSE_TOPIC', 'POSE_TOPIC', 'SCAN_TOPIC', 'SENSOR_QOS',
    'STATE_QOS',
    'STATUS_KEYS', 'STATUS_TOPIC', 'TWIST_TOPIC', 'WORLD_FRAME', 'ShutdownRequest',
    'UnitScale', 'all_finite', 'arena_markers', 'base_frame', 'laser_frame',
    'laserscan_msg', 'make_executor', 'ns_to_seconds', 'odometry_msg', 'parse_ids',
    'pose_stamped_msg', 'position_from_pose', 'quaternion_to_yaw', 'robot_namespace',
    'robot_topic', 'scan_from_msg', 'seconds_to_ns', 'spin_until_shutdown',
    'stamp_ns', 'state_from_odometry', 'status_msg', 'status_values', 'time_msg',
    'twist_msg', 'twist_stamped_msg', 'update_odometry', 'update_pose_stamped', 'update_scan',
    'update_status',
    'velocity_from_twist', 'yaw_to_quaternion', 'ENCLAVE_FILES', 'refuse_insecure',
    'security_problem', 'ConfigError', 'ConfiguredNode', 'run_node_main',
]
