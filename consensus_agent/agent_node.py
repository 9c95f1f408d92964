"""
The consensus agent node: one robot's rclpy shell around the algorithm core.

``ros2 run consensus_agent agent --ros-args -p id:=1 -r __ns:=/robot1``

The node is thin: messages in, :class:`consensus_agent.behaviours.Agent` steps,
messages out.  It converts SI units (topics) to the scenario's units (core)
and back with :class:`consensus_agent.ros_interface.UnitScale`, filters
broadcasts for no-comm zones with :class:`consensus_agent.geometry.PolygonSet`
exactly as the batch simulator does, and publishes ``cmd_vel``, its own
broadcast and a status.

Namespace: topics are relative (``odom``, ``scan``, ``cmd_vel``,
``consensus/...``).  :func:`main` starts the node in ``/robot<id>`` when no
namespace was given on the command line (``-r __ns:=...``): it reads ``id``
with a short-lived probe node first.  A node built in code keeps the namespace
it is given (``namespace=`` keyword); neighbours are always reached at
``peer_pose_topic`` (``/robot{id}/consensus/pose``).

Parameters (all declared here, typed by their default; values in SI units
and overriding the scenario's, which are the defaults, shown rounded to 12
significant digits; a value equal to its default keeps the scenario's exact
value in core units):

``id`` (int, read-only, required, >= 1)
    robot id; robot ``id`` of the scenario (its start pose and adjacency row).
``scenario`` (string, read-only)
    a shipped scenario name or a path (default ``paper_set1_5pct``).
``behaviour`` (string)
    one of ``consensus_agent.behaviours.BEHAVIOURS`` (memoryless, peer,
    backtracking, history, ...); default the scenario's.
``neighbours`` (int array, read-only)
    ids heard (default the scenario's adjacency row: A[id][j] = 1).
``period`` (s, read-only), ``ccr`` (m), ``accel``, ``decel`` (m/s^2),
``v_max`` (m/s; v_min = -v_max), ``b1``, ``b2`` (steps), ``phi_b`` (rad)
    the behaviour's constants.
``link_delay`` (s, read-only)
    tau_j, one value for every link; left at its default (the largest of
    the scenario's delays of this agent's links) the scenario's per-link
    values are kept.
``processing_delay`` (s, read-only)
    tau_i.
``no_comm_zones`` (string)
    YAML list of polygons in metres, in the ``map`` frame.  Each polygon is a
    list of [x, y] vertices or ``{box: [x0, x1, y0, y1]}``, e.g.
    ``"[{box: [0.895, 1.005, 0.45, 0.56]}, [[0.3, 0.44], [0.41, 0.44], [0.41, 0.55]]]"``;
    ``[]`` for none.  Default: the scenario's zones.
``cmd_vel_stamped`` (bool, read-only)
    TwistStamped (ros2_control's diff_drive_controller, Nav2) instead of Twist.
``odom_topic``, ``scan_topic``, ``cmd_vel_topic``, ``peer_pose_topic`` (read-only)
    topic names (a rosaria2 PatrolBot driver publishes odometry on ``pose``).
``scan_flipped`` (bool)
    the laser is mounted upside down (beam angles negated).
``lockstep`` (bool, read-only), ``lockstep_timeout`` (s)
    step on the simulator's samples (below) and how long to wait for them.
``watchdog_timeout`` (s)
    odometry or scan older than this (wall time) stops the robot; the default
    0.4 s with the 0.05 s watchdog period puts the zero out within 0.5 s of
    the last sample (two samples of a 5 Hz simulator may be late first).
``peer_max_age``, ``peer_max_future`` (s), ``peer_jump_tolerance`` (m)
    the limits of :class:`consensus_agent.peer_filter.PeerFilter` (below).
``emulate_drop`` (0..1), ``emulate_delay``, ``emulate_jitter`` (s),
``emulate_silent_peers`` (ids, e.g. ``"2,4"``), ``emulate_seed`` (all read-only)
    a lossy, slow link emulated in the receive path
    (:class:`consensus_agent.link_emulation.LinkEmulator`, seeded): each
    received broadcast is dropped with probability ``emulate_drop`` (always
    for a silent peer), else held back ``emulate_delay`` plus a uniform
    ``emulate_jitter`` of node-clock time, then checked and cached as if it
    had only just arrived.  Free-running mode only (lock-step waits for every
    broadcast of a step).
``executor`` (events or single, read-only)
    the executor :func:`main` spins the node with.

Bad peer data: every received broadcast passes
:class:`consensus_agent.peer_filter.PeerFilter` before the zone filter and
the core.  It is rejected when a value is NaN, infinite or absurdly large,
the quaternion is not a unit one, the stamp is zero, older than
``peer_max_age`` or more than ``peer_max_future`` ahead of the receiver's
clock, the frame is not ``map``, or the sender would have jumped further than
``v_max * dt + peer_jump_tolerance`` since its last accepted sample.  Each
rejection is counted by reason (status value ``peer_rejected``, e.g.
``jump=2,stale=1``; ``rejected`` counts every rejected message) and logged at
most once a second.  The receiver's clock is the node clock in free-running
mode and the newest odometry stamp in lock-step mode.  Only in lock-step mode
is a zero stamp accepted: the simulator's first sample is at t = 0 there, and
every stamp is a sample time of the simulator (it is checked as if stamped
1 ns, so the jump check of the next sample still works).  A jump back of the
node clock (a new run) forgets the jump references with the core's history.

Clock jumps (free-running): node time before that of the last tick, or
later than ``max(peer_max_age, 10 periods)`` after it, seen at a tick or
when a broadcast arrives (sim time restarted or skipped; a paused clock does
not count: no tick runs meanwhile), resets
the core (:meth:`Agent.reset`), the peer filter's references, the inbox and
the emulated link, and commands zero for that tick; the next tick starts
afresh (broadcast only for ``step_min`` steps).

Untrusted peers: once a second (steady clock) the agent counts the
publishers on each neighbour's broadcast topic
(``get_publishers_info_by_topic``).  With more than one, that neighbour is
untrusted: a warning names the publishing nodes, the status value
``untrusted`` lists it, and its broadcasts are dropped (counted in
``untrusted_dropped``) until there is again exactly one publisher.  Jazzy's
messages carry no publisher id, so while two publish nobody can tell which
sample is genuine.  This does *not* detect a spoofer that is the only
publisher (the real robot is down or was never there) or one that replaced
the original between two checks; a spoofer may also get samples through in
the second before a check.  Authentication needs SROS2 (DDS security with
signed permissions); the PyPI Fast DDS has no security plugins, and the
nodes refuse to start when security is asked for but cannot be enforced.

Free-running mode (default, real robots): a timer at ``period`` on the node
clock (ROS time; sim time with ``use_sim_time``).  Each tick publishes the own
broadcast from the latest odometry (stamped with its sample time), feeds the
received broadcasts through the zone filter into the core, steps the core at
t = now and publishes ``cmd_vel``.  A tick that comes more than half a period
late on the node clock (the executor was busy) counts the periods it missed
in the status value ``missed_periods``.  A watchdog on the steady clock (it
fires even when /clock stops) publishes zero and holds while odometry or scan
is older than ``watchdog_timeout``.

Lock-step mode (``lockstep:=true``, with the simulator node in lock-step):
the step for sample time t runs once the odometry stamped t, the scan
stamped t and a broadcast stamped t from every neighbour have arrived (a
broadcast that the zone filter then drops has arrived too); on the odometry's
arrival the agent first publishes its own broadcast stamped t.  Then the zone
filter (sender's position in the message, own position at t), the core step
at t and exactly one ``cmd_vel`` (stamped t when stamped) and one status.
This is the batch simulator's order of events, so a lock-step run reproduces
its trajectories.  After ``lockstep_timeout`` seconds of wall time the step
runs with what has arrived (a warning names what is missing).  The watchdog
publishes nothing in lock-step mode: the simulated bases do not move while the
simulator waits.

Before its first step the agent publishes a status with step 0 five times a
second whose value ``ready`` tells whether every subscription and publisher
it needs has matched its peer (the simulator's start barrier).

Exit status: 0 on SIGINT/SIGTERM (after a zero ``cmd_vel`` went out), 2 on a
bad parameter or scenario (one error line, no traceback), and 2 before any
node is created when ``ROS_SECURITY_ENABLE=true`` but security cannot be
enforced (:func:`consensus_agent.ros_interface.security_problem`): never a
silent fall-back to plaintext.
"""

from dataclasses import replace
import functools
import math
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from consensus_agent.behaviours import Agent, AgentParams, BEHAVIOURS, Command, Mode
from consensus_agent.geometry import polygon_array, PolygonSet
from consensus_agent.group import open_links
from consensus_agent.link_emulation import LinkEmulation, LinkEmulator
from consensus_agent.model import UnicycleState
from consensus_agent.peer_filter import PeerFilter, PeerFilterParams, REASONS
from consensus_agent.ros_interface import (
    base_frame, CMD_VEL_TOPIC, ConfigError, ConfiguredNode, declare_typed, EXECUTORS,
    make_executor, ns_to_seconds, ODOM_TOPIC, parse_ids, PEER_POSE_TOPIC, pose_stamped_msg,
    POSE_TOPIC, position_from_pose, refuse_insecure, robot_namespace, scan_from_msg,
    SCAN_TOPIC, SENSOR_QOS, ShutdownRequest, spin_until_shutdown, stamp_ns,
    state_from_odometry, STATE_QOS, status_msg, STATUS_TOPIC, twist_msg, twist_stamped_msg,
    TWIST_TOPIC, UnitScale, update_pose_stamped, update_status, WORLD_FRAME)
from consensus_agent.scenario_loader import load_scenario, ScenarioError
from consensus_sim.world import beam_angles
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import LaserScan
import yaml

NODE_NAME = 'agent'
DEFAULT_SCENARIO = 'paper_set1_5pct'
#: Steady-clock period of the watchdog / lock-step timeout check, s.
WATCHDOG_PERIOD = 0.05
#: How often the start-up status is published before the first step, s.
READY_PERIOD = 0.2
#: How often topic types are checked for a mismatch (wrong message type), s.
TYPE_CHECK_PERIOD = 5.0
_TOPIC_TYPES = {'odom': 'nav_msgs/msg/Odometry', 'scan': 'sensor_msgs/msg/LaserScan'}
_HUGE = 1.0e6
#: Peer-filter reasons that make a broadcast's stamp untrustworthy (lock-step
#: then does not count it as arrived for that stamp).
_STAMP_REASONS = frozenset({'not_finite', 'zero_stamp', 'stale', 'future'})
#: How often the publishers of each neighbour's broadcast topic are counted, s.
PUBLISHER_CHECK_PERIOD = 1.0
#: A free-running tick later than this many periods (or peer_max_age, if longer)
#: after the last tick is a jump of the clock, as is any step back.
CLOCK_JUMP_PERIODS = 10
#: Minimum interval between two warnings about rejected broadcasts, s.
REJECT_LOG_PERIOD = 1.0


# --------------------------------------------------------------------------- zones

def missed_periods(gap_ns: int, period: float) -> int:
    """
    Return how many control periods a timer missed between two ticks ``gap_ns`` apart.

    A tick more than half a period late counts the whole periods it skipped:
    a gap of 1.4 T misses none, 1.6 T one, 2.6 T two.
    """
    return max(0, math.floor(gap_ns * 1e-9 / period + 0.5) - 1)


def readable(value: float) -> float:
    """Return ``value`` rounded to 12 significant digits (0.0050000000000000001 -> 0.005)."""
    return float('%.12g' % value)


def zones_to_yaml(zones: Sequence, scale: UnitScale) -> str:
    """Return scenario-unit polygons as the ``no_comm_zones`` YAML (metres)."""
    polygons = [[[readable(scale.to_si(x)), readable(scale.to_si(y))] for x, y in polygon]
                for polygon in zones]
    return yaml.safe_dump(polygons, default_flow_style=True, width=1 << 30).strip()


def zones_from_yaml(text: str, scale: UnitScale) -> Tuple[Tuple[Tuple[float, float], ...], ...]:
    """
    Parse the ``no_comm_zones`` YAML (metres) into scenario-unit polygons.

    Raises ValueError with a readable reason.
    """
    try:
        data = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as exc:
        raise ValueError('not valid YAML (%s)' % str(exc).replace('\n', ' ')) from None
    if data is None:
        data = []
    if not isinstance(data, list):
        raise ValueError('expected a YAML list of polygons, got %s' % type(data).__name__)
    polygons = []
    for k, item in enumerate(data):
        if isinstance(item, dict):
            box = item.get('box')
            if set(item) != {'box'} or not isinstance(box, list) or len(box) != 4:
                raise ValueError('zone %d: a mapping must be {box: [x0, x1, y0, y1]}' % k)
            x0, x1, y0, y1 = box
            vertices = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
        elif isinstance(item, list):
            vertices = item
        else:
            raise ValueError('zone %d: expected a list of [x, y] or {box: [...]}' % k)
        try:
            v = polygon_array(vertices)
        except (TypeError, ValueError) as exc:
            raise ValueError('zone %d: %s' % (k, exc)) from None
        if not np.all(np.isfinite(v)):
            raise ValueError('zone %d: coordinates must be finite numbers' % k)
        if isinstance(item, dict) and not (x1 > x0 and y1 > y0):
            raise ValueError('zone %d: a box needs x0 < x1 and y0 < y1' % k)
        polygons.append(tuple((scale.from_si(x), scale.from_si(y)) for x, y in v.tolist()))
    return tuple(polygons)


# --------------------------------------------------------------------------- the node


class AgentNode(ConfiguredNode):
    """One consensus agent: odometry, scan and peers' broadcasts in, cmd_vel out."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the core agent and the ROS endpoints."""
        super().__init__(NODE_NAME, **kwargs)

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._declare_and_load()
        self._make_endpoints()
        self.get_logger().info(
            'agent %d (%s) in %s: scenario %s, behaviour %s, neighbours %s, period %g s, '
            '%s, %d no-comm zone(s), cmd_vel %s on %s' % (
                self.agent_id, self.get_fully_qualified_name(), self.get_namespace(),
                self.scenario.name, self.agent.behaviour, list(self.neighbours), self.period,
                'lock-step' if self.lockstep else 'free-running', len(self.zones),
                'TwistStamped' if self.cmd_vel_stamped else 'Twist', self.cmd_pub.topic_name))

    def _declare(self, name: str, default, description: str, read_only: bool = False,
                 low: Optional[float] = None, high: Optional[float] = None,
                 constraints: str = ''):
        """Declare a parameter typed by ``default``; return its value."""
        return declare_typed(self, name, default, description, read_only, low, high,
                             constraints)

    def _declare_and_load(self) -> None:
        scenario = self.declare_scenario(
            DEFAULT_SCENARIO,
            'A shipped scenario name (e.g. case_c_5pct) or the path of a scenario file; '
            'its values are the defaults of the other parameters.')
        agent_id = self._declare('id', 0, 'Robot id (1-based): the scenario robot it drives, '
                                 'its namespace /robot<id>.', read_only=True,
                                 constraints='required, 1 <= id <= robots in the scenario')
        if not 1 <= agent_id <= scenario.n:
            raise ConfigError("parameter 'id': %s; give -p id:=N with 1 <= N <= %d (the "
                              'robots of scenario %s)' % (
                                  'missing (required)' if agent_id == 0
                                  else '%d is out of range' % agent_id,
                                  scenario.n, scenario.name))
        self.agent_id = agent_id
        index = agent_id - 1
        self._base_params = AgentParams.from_scenario(scenario, index)
        base, scale = self._base_params, self.scale
        row = [j + 1 for j in scenario.neighbours(index)]
        self._scenario_row = tuple(row)
        self._defaults = {
            'behaviour': scenario.behaviour,
            'period': base.period,
            'ccr': readable(scale.to_si(base.ccr)),
            'accel': readable(scale.to_si(base.limits.accel)),
            'decel': readable(scale.to_si(base.limits.decel)),
            'v_max': readable(scale.to_si(base.limits.v_max)),
            'b1': base.b1,
            'b2': base.b2,
            'phi_b': base.phi_b,
            'link_delay': max(base.link_delays.values(), default=0.0),
            'processing_delay': base.processing_delay,
            'no_comm_zones': zones_to_yaml(scenario.zones, scale),
        }
        d = self._defaults
        values = {}
        values['behaviour'] = self._declare(
            'behaviour', d['behaviour'], 'What to do on loss of communication: '
            + ', '.join(BEHAVIOURS) + '.', constraints='one of ' + ', '.join(BEHAVIOURS))
        values['neighbours'] = self._declare(
            'neighbours', row, 'Ids of the robots this one hears (its adjacency row, '
            'A[id][j] = 1).', read_only=True)
        values['period'] = self._declare('period', d['period'], 'Control period T, s.',
                                         read_only=True, low=1e-3, high=60.0)
        values['ccr'] = self._declare('ccr', d['ccr'], 'Consensus circle radius, m.',
                                      low=0.0, high=_HUGE)
        values['accel'] = self._declare('accel', d['accel'], 'Acceleration a, m/s^2 (> 0).',
                                        low=0.0, high=_HUGE)
        values['decel'] = self._declare('decel', d['decel'], 'Deceleration d, m/s^2 (> 0).',
                                        low=0.0, high=_HUGE)
        values['v_max'] = self._declare('v_max', d['v_max'],
                                        'Top speed, m/s (> 0); reverse down to -v_max.',
                                        low=0.0, high=_HUGE)
        values['b1'] = self._declare('b1', d['b1'], 'Steps of reversing in a back-track.',
                                     low=0, high=1_000_000)
        values['b2'] = self._declare('b2', d['b2'], 'Steps forward after the turn.',
                                     low=0, high=1_000_000)
        values['phi_b'] = self._declare('phi_b', d['phi_b'],
                                        'Turn after backing up, rad.', low=0.0, high=math.pi)
        values['link_delay'] = self._declare(
            'link_delay', d['link_delay'], 'Communication delay tau_j of every link, s '
            "(at its default the scenario's per-link delays are kept).", read_only=True,
            low=0.0, high=60.0)
        values['processing_delay'] = self._declare(
            'processing_delay', d['processing_delay'], 'Own processing delay tau_i, s.',
            read_only=True, low=0.0, high=60.0)
        values['no_comm_zones'] = self._declare(
            'no_comm_zones', d['no_comm_zones'],
            'No-comm zones: YAML list of polygons in metres (map frame), each a list of '
            '[x, y] or {box: [x0, x1, y0, y1]}; [] for none.')
        self.cmd_vel_stamped = self._declare(
            'cmd_vel_stamped', False, 'Publish geometry_msgs/TwistStamped on cmd_vel '
            '(diff_drive_controller, Nav2) instead of Twist (rosaria2, Stage).', read_only=True)
        self.odom_topic = self._declare('odom_topic', ODOM_TOPIC, 'Odometry topic '
                                        '(nav_msgs/Odometry); rosaria2 uses pose.',
                                        read_only=True)
        self.scan_topic = self._declare('scan_topic', SCAN_TOPIC,
                                        'Laser topic (sensor_msgs/LaserScan).', read_only=True)
        self.cmd_vel_topic = self._declare('cmd_vel_topic', CMD_VEL_TOPIC,
                                           'Velocity command topic.', read_only=True)
        self.peer_pose_topic = self._declare(
            'peer_pose_topic', PEER_POSE_TOPIC, "Topic of neighbour {id}'s broadcast "
            '(a format with {id}).', read_only=True)
        values['scan_flipped'] = self._declare(
            'scan_flipped', False, 'The laser is mounted upside down: negate beam angles.')
        self.lockstep = self._declare(
            'lockstep', False, "Step on the simulator's samples (odom, scan and every "
            "neighbour's broadcast stamped t) instead of a timer.", read_only=True)
        values['lockstep_timeout'] = self._declare(
            'lockstep_timeout', 5.0, "Lock-step: wall seconds to wait for a step's "
            'messages before stepping without them.', low=1e-3, high=3600.0)
        values['watchdog_timeout'] = self._declare(
            'watchdog_timeout', 0.4, 'Odometry or scan older than this (wall s) stops '
            'the robot (free-running).', low=1e-3, high=3600.0)
        values['peer_max_age'] = self._declare(
            'peer_max_age', 2.0, "A neighbour's broadcast stamped longer ago than this "
            "(receiver's clock, s) is rejected as stale.", low=1e-3, high=3600.0)
        values['peer_max_future'] = self._declare(
            'peer_max_future', 0.5, "A neighbour's broadcast stamped further ahead of the "
            "receiver's clock than this (s) is rejected.", low=0.0, high=3600.0)
        values['peer_jump_tolerance'] = self._declare(
            'peer_jump_tolerance', readable(scale.to_si(5.0)),
            'Slack on v_max * dt (m): a neighbour that moved further than v_max * dt + this '
            'since its last accepted broadcast is rejected (jump).', low=0.0, high=_HUGE)
        self.link_emulation = self._declare_emulation()
        self.executor_kind = self._declare(
            'executor', 'events', 'Executor of main(): events (EventsExecutor) or single '
            '(SingleThreadedExecutor).', read_only=True,
            constraints='one of ' + ', '.join(EXECUTORS))
        if self.executor_kind not in EXECUTORS:
            raise ConfigError("parameter 'executor': %r is not one of %s" % (
                self.executor_kind, ', '.join(EXECUTORS)))
        if '{id}' not in self.peer_pose_topic:
            raise ConfigError("parameter 'peer_pose_topic': %r has no {id} placeholder"
                              % self.peer_pose_topic)
        neighbours = tuple(values['neighbours'])
        problem = self._check_neighbours(neighbours)
        if problem:
            raise ConfigError("parameter 'neighbours': " + problem)
        self.neighbours = neighbours
        self._values = values
        try:
            params, behaviour, zones = self._core_config(values)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.period = params.period
        self.zones = zones
        self._zone_set = PolygonSet(zones)
        self.scan_flipped = bool(values['scan_flipped'])
        laser = scenario.laser
        self._beam_angles = beam_angles(laser.beams, laser.fov)
        self.agent = Agent(agent_id, neighbours, behaviour, params)
        self.peer_filter = PeerFilter(self._filter_params())
        self.link = LinkEmulator(self.link_emulation) if self.link_emulation.active else None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

    def _declare_emulation(self) -> LinkEmulation:
        drop = self._declare('emulate_drop', 0.0, 'Emulated link: probability of dropping a '
                             'received broadcast.', read_only=True, low=0.0, high=1.0)
        delay = self._declare('emulate_delay', 0.0, 'Emulated link: delay of a received '
                              'broadcast, s (node clock).', read_only=True, low=0.0, high=60.0)
        jitter = self._declare('emulate_jitter', 0.0, 'Emulated link: extra uniform delay '
                               'in [0, jitter], s.', read_only=True, low=0.0, high=60.0)
        silent = self._declare('emulate_silent_peers', '', 'Emulated link: ids whose '
                               'broadcasts never arrive, comma-separated ("" for none).',
                               read_only=True)
        seed = self._declare('emulate_seed', 0, 'Emulated link: random seed.',
                             read_only=True, low=0, high=2 ** 31 - 1)
        try:
            silent_ids = frozenset(parse_ids(silent))
        except ValueError:
            raise ConfigError("parameter 'emulate_silent_peers': expected ids like 2,4, "
                              'got %r' % silent) from None
        emulation = LinkEmulation(drop_probability=drop, delay_s=delay, jitter_s=jitter,
                                  silent_peers=silent_ids, seed=seed)
        if emulation.active and self.lockstep:
            raise ConfigError('parameters emulate_*: a link emulation needs free-running '
                              'mode (lockstep:=false)')
        return emulation

    def _filter_params(self) -> PeerFilterParams:
        """Return the peer filter's limits from the parameters (core units)."""
        values = self._values
        return PeerFilterParams(
            v_max=max(abs(self.agent.params.limits.v_max), abs(self.agent.params.limits.v_min)),
            max_age=float(values['peer_max_age']),
            max_future=float(values['peer_max_future']),
            jump_tolerance=self.scale.from_si(float(values['peer_jump_tolerance'])),
            frame_id=WORLD_FRAME)

    def _check_neighbours(self, neighbours: Sequence[int]) -> str:
        if not neighbours:
            return 'at least one neighbour is needed'
        if len(set(neighbours)) != len(neighbours):
            return '%s lists an id twice' % list(neighbours)
        if any(j < 1 for j in neighbours):
            return '%s: ids are >= 1' % list(neighbours)
        if self.agent_id in neighbours:
            return '%s lists the agent itself (%d)' % (list(neighbours), self.agent_id)
        return ''

    def _core_config(self, values: Dict) -> Tuple[AgentParams, str, tuple]:
        """
        Return (AgentParams, behaviour, zones) from parameter values.

        A value equal to its default (the scenario's, in SI) leaves the
        scenario's value, in core units, untouched: no round trip through
        metres.  Raises ValueError naming the parameter.
        """
        d, scale, base = self._defaults, self.scale, self._base_params
        behaviour = values['behaviour']
        if behaviour not in BEHAVIOURS:
            raise ValueError("parameter 'behaviour': %r is not one of %s" % (
                behaviour, ', '.join(BEHAVIOURS)))
        for name in ('accel', 'decel', 'v_max', 'period'):
            if not values[name] > 0.0:
                raise ValueError('parameter %r: must be > 0, got %r' % (name, values[name]))

        def changed(name):
            return values[name] != d[name]

        limits = {}
        for name in ('accel', 'decel'):
            if changed(name):
                limits[name] = scale.from_si(values[name])
        if changed('v_max'):
            limits['v_max'] = scale.from_si(values['v_max'])
            limits['v_min'] = -limits['v_max']
        overrides = {}
        if limits:
            overrides['limits'] = replace(base.limits, **limits)
        if changed('ccr'):
            overrides['ccr'] = scale.from_si(values['ccr'])
        for name in ('period', 'b1', 'b2', 'phi_b'):
            if changed(name):
                overrides[name] = values[name]
        if changed('b1'):
            overrides['backtrack_max_steps'] = max(base.backtrack_max_steps, 4 * values['b1'])
        if changed('processing_delay'):
            overrides['processing_delay'] = values['processing_delay']
        delay = values['link_delay']
        if changed('link_delay'):
            overrides['link_delays'] = {j: delay for j in self.neighbours}
        elif tuple(self.neighbours) != self._scenario_row:
            overrides['link_delays'] = {j: base.link_delays.get(j, delay)
                                        for j in self.neighbours}
        if values['no_comm_zones'] == d['no_comm_zones']:
            zones = tuple(self.scenario.zones)
        else:
            try:
                zones = zones_from_yaml(values['no_comm_zones'], scale)
            except ValueError as exc:
                raise ValueError("parameter 'no_comm_zones': %s" % exc) from None
        params = replace(base, **overrides) if overrides else base
        return params, behaviour, zones

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for p in parameters:
            if p.name in values:
                values[p.name] = p.value
        try:
            self._core_config(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters: List[Parameter]) -> None:
        touched = [p.name for p in parameters if p.name in self._values]
        if not touched:
            return
        for p in parameters:
            if p.name in self._values:
                self._values[p.name] = p.value
        params, behaviour, zones = self._core_config(self._values)
        self.agent.params = params
        self.agent.behaviour = behaviour
        self.zones = zones
        self._zone_set = PolygonSet(zones)
        self.scan_flipped = bool(self._values['scan_flipped'])
        self.peer_filter.params = self._filter_params()
        self.get_logger().info('parameters changed: %s' % ', '.join(
            '%s=%r' % (name, self._values[name]) for name in touched))

    # ------------------------------------------------------------------ endpoints
    def _make_endpoints(self) -> None:
        self.frame_id = base_frame(self.agent_id)
        try:
            self.cmd_pub = self.create_publisher(
                TwistStamped if self.cmd_vel_stamped else Twist, self.cmd_vel_topic, STATE_QOS)
            self.pose_pub = self.create_publisher(PoseStamped, POSE_TOPIC, STATE_QOS)
            self.twist_pub = self.create_publisher(TwistStamped, TWIST_TOPIC, STATE_QOS)
            self.status_pub = self.create_publisher(DiagnosticStatus, STATUS_TOPIC, STATE_QOS)
            self.odom_sub = self.create_subscription(Odometry, self.odom_topic,
                                                     self.on_odom, STATE_QOS)
            self.scan_sub = self.create_subscription(LaserScan, self.scan_topic,
                                                     self.on_scan, SENSOR_QOS)
            self.peer_subs = {
                j: self.create_subscription(
                    PoseStamped, self.peer_pose_topic.format(id=j),
                    functools.partial(self.on_peer_pose, j), STATE_QOS)
                for j in self.neighbours}
        except (ValueError, TypeError, rclpy.exceptions.InvalidTopicNameException) as exc:
            raise ConfigError('bad topic name: %s' % exc) from None
        self._pose_msg = pose_stamped_msg(0.0, 0.0, 0.0, 0, self.scale)
        self._status_msg = status_msg(self.get_fully_qualified_name(),
                                      'robot%d' % self.agent_id, '', {})
        # What the agent has seen, all cached by the callbacks.
        self._odom: Dict[int, UnicycleState] = {}          # stamp ns -> state (core units)
        self._latest_odom: Optional[Tuple[int, UnicycleState]] = None
        self._odom_wall: Optional[int] = None              # steady ns of the last odom
        self._scans: Dict[int, tuple] = {}                 # stamp ns -> (ranges, angles)
        self._latest_scan: Optional[Tuple[int, tuple]] = None
        self._scan_wall: Optional[int] = None
        self._inbox: List[Tuple[int, int, float, float]] = []   # (j, stamp ns, x, y)
        self._arrived: Dict[int, set] = {}                 # stamp ns -> ids (lock-step)
        self._pending: Optional[int] = None                # lock-step: stamp waited for
        self._pending_since = 0
        self._last_step_ns: Optional[int] = None
        self._last_tick_ns: Optional[int] = None           # free-running: node time
        self._jumped = False                               # a jump seen between ticks
        self._last_cmd: Optional[Command] = None
        self._last_mode: Optional[Mode] = None
        self._hold = ''
        self._last_type_check = -math.inf
        # Tallies of what the shell did.
        self.dropped_in_zone = 0
        self.rejected = 0
        self.lockstep_timeouts = 0
        self.watchdog_stops = 0
        self.missed_periods = 0
        self.steps = 0
        self._expected_listeners = sum(
            1 for i in range(self.scenario.n)
            if i != self.agent_id - 1 and self.scenario.adjacency[i][self.agent_id - 1])
        self._watchdog = self.create_timer(WATCHDOG_PERIOD, self._on_watchdog,
                                           clock=self._steady)
        self._ready_timer = self.create_timer(READY_PERIOD, self._publish_ready,
                                              clock=self._steady)
        self.untrusted: Dict[int, List[str]] = {}          # peer -> its publishers
        self.untrusted_dropped = 0
        self._publisher_timer = self.create_timer(PUBLISHER_CHECK_PERIOD,
                                                  self.check_publishers, clock=self._steady)
        self._tick_timer = None
        if not self.lockstep:
            self._tick_timer = self.create_timer(self.period, self.on_tick)

    # ------------------------------------------------------------------ callbacks
    def _steady_ns(self) -> int:
        return self._steady.now().nanoseconds

    def on_odom(self, msg: Odometry) -> None:
        """Cache an odometry sample; in lock-step, try to step."""
        state = state_from_odometry(msg, self.scale)
        if state is None:
            self._reject('odometry')
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp == 0 and not self.lockstep:
            stamp = self.get_clock().now().nanoseconds
        self._latest_odom = (stamp, state)
        self._odom_wall = self._steady_ns()
        if self.lockstep:
            if self._last_step_ns is not None and stamp <= self._last_step_ns:
                if stamp < self._last_step_ns:
                    self._restart('odometry stamped %.3f s, before the last step (%.3f s)'
                                  % (ns_to_seconds(stamp), ns_to_seconds(self._last_step_ns)))
                else:
                    return
            self._odom[stamp] = state
            self.advance_lockstep()

    def on_scan(self, msg: LaserScan) -> None:
        """Cache a laser scan (ranges in core units)."""
        scan = scan_from_msg(msg, self.scale, self.scan_flipped, self._beam_angles)
        if scan is None:
            self._reject('scan')
            return
        stamp = stamp_ns(msg.header.stamp)
        self._latest_scan = (stamp, scan)
        self._scan_wall = self._steady_ns()
        if self.lockstep:
            if self._last_step_ns is None or stamp > self._last_step_ns:
                self._scans[stamp] = scan
            self.advance_lockstep()

    def on_peer_pose(self, peer_id: int, msg: PoseStamped) -> None:
        """Take neighbour ``peer_id``'s broadcast, through the emulated link if any."""
        if peer_id in self.untrusted:
            self.untrusted_dropped += 1
            return
        if not self.lockstep:
            now_ns = self.get_clock().now().nanoseconds
            jump = self._clock_jump(now_ns)
            if jump:                    # before the filter judges it by the old clock
                self._restart(jump)
                self._jumped = True
                self._last_tick_ns = now_ns
        if self.link is None:
            self.accept_peer_pose(peer_id, msg)
            return
        now = ns_to_seconds(self.get_clock().now().nanoseconds)
        self.link.offer(peer_id, (peer_id, msg), now)
        self.release_link()

    def check_publishers(self) -> Dict[int, List[str]]:
        """Count the publishers of every neighbour's broadcast; return the untrusted ones."""
        for j, sub in self.peer_subs.items():
            infos = self.get_publishers_info_by_topic(sub.topic_name)
            names = sorted('%s/%s' % (i.node_namespace.rstrip('/'), i.node_name)
                           for i in infos)
            if len(names) > 1:
                if self.untrusted.get(j) != names:
                    self.get_logger().warn(
                        '%s has %d publishers (%s): not trusting robot %d until there is '
                        'one again' % (sub.topic_name, len(names), ', '.join(names), j))
                self.untrusted[j] = names
            elif j in self.untrusted:
                del self.untrusted[j]
                self.peer_filter.forget(j)
                self.get_logger().info('%s has %d publisher(s) again: trusting robot %d'
                                       % (sub.topic_name, len(names), j))
        return dict(self.untrusted)

    def release_link(self) -> int:
        """Pass the emulated link's due broadcasts on; return how many."""
        if self.link is None:
            return 0
        due = self.link.due(ns_to_seconds(self.get_clock().now().nanoseconds))
        for peer_id, msg in due:
            self.accept_peer_pose(peer_id, msg)
        return len(due)

    def accept_peer_pose(self, peer_id: int, msg: PoseStamped) -> None:
        """Check neighbour ``peer_id``'s broadcast, cache it (zone-filtered at the step)."""
        stamp = stamp_ns(msg.header.stamp)
        reason = self.check_peer(peer_id, stamp, msg)
        if reason is not None:
            self._reject_peer(peer_id, reason, stamp)
            if self.lockstep and reason not in _STAMP_REASONS:
                self._arrived.setdefault(stamp, set()).add(peer_id)
                self.advance_lockstep()
            return
        xy = position_from_pose(msg, self.scale)
        self._inbox.append((peer_id, stamp, xy[0], xy[1]))
        if self.lockstep:
            self._arrived.setdefault(stamp, set()).add(peer_id)
            self.advance_lockstep()

    def filter_now(self) -> Optional[float]:
        """Return the receiver's clock for the peer filter (s), None if not known yet."""
        if self.lockstep:
            return ns_to_seconds(self._latest_odom[0]) if self._latest_odom is not None \
                else None
        now = self.get_clock().now().nanoseconds
        return ns_to_seconds(now) if now > 0 else None

    def check_peer(self, peer_id: int, stamp: int, msg: PoseStamped) -> Optional[str]:
        """Return why broadcast ``msg`` of ``peer_id`` is rejected, None to accept it."""
        p, q = msg.pose.position, msg.pose.orientation
        t = ns_to_seconds(stamp)
        if stamp == 0 and self.lockstep:
            t = 1e-9
        scale = self.scale.from_si
        try:
            x, y = scale(p.x), scale(p.y)
        except (OverflowError, ZeroDivisionError):
            x = y = math.inf
        return self.peer_filter.check(peer_id, t, x, y, (q.x, q.y, q.z, q.w),
                                      msg.header.frame_id, now=self.filter_now())

    def _reject_peer(self, peer_id: int, reason: str, stamp: int) -> None:
        self.rejected += 1
        self.get_logger().warn(
            'rejected a broadcast of robot %d stamped %.3f s: %s (so far %s)' % (
                peer_id, ns_to_seconds(stamp), reason, self.peer_rejected_text()),
            throttle_duration_sec=REJECT_LOG_PERIOD)

    def peer_rejected_text(self) -> str:
        """Return the rejected broadcasts by reason, e.g. ``jump=2,stale=1``."""
        counts = self.peer_filter.rejected
        return ','.join('%s=%d' % (r, counts[r]) for r in REASONS if counts.get(r))

    def _reject(self, what: str) -> None:
        self.rejected += 1
        self.get_logger().warn('rejected a %s with non-finite values (%d so far)'
                               % (what, self.rejected), throttle_duration_sec=5.0)

    def _restart(self, why: str) -> None:
        """Forget everything after a jump back in time (a new simulation run)."""
        self.get_logger().warn('%s: starting over' % why)
        self.agent.reset()
        self.peer_filter.forget()
        if self.link is not None:
            self.link.clear()
        self._odom.clear()
        self._scans.clear()
        self._arrived.clear()
        self._inbox.clear()
        self._pending = None
        self._last_step_ns = None
        self._last_mode = None
        self.steps = 0

    # ------------------------------------------------------------------ the step
    def deliver_broadcasts(self, own_xy: Tuple[float, float],
                           up_to: Optional[int] = None) -> int:
        """
        Pass cached broadcasts stamped no later than ``up_to`` ns to the core.

        A broadcast is dropped (and counted) when the sender's position in it or
        ``own_xy`` lies inside a no-comm zone
        (:func:`consensus_agent.group.open_links`, as in the batch simulator).
        Returns how many were delivered.
        """
        if up_to is None:
            due, keep = self._inbox, []
        else:
            due = [item for item in self._inbox if item[1] <= up_to]
            keep = [item for item in self._inbox if item[1] > up_to]
        self._inbox = keep
        if not due:
            return 0
        links, dropped = open_links(self._zone_set, np.array([own_xy], dtype=float),
                                    np.array([(x, y) for _, _, x, y in due], dtype=float),
                                    np.ones((1, len(due)), dtype=bool))
        self.dropped_in_zone += dropped
        delivered = 0
        for (peer, stamp, x, y), open_ in zip(due, links[0].tolist()):
            if not open_:
                continue
            self.agent.receive(peer, ns_to_seconds(stamp), x, y)
            delivered += 1
        return delivered

    def publish_broadcast(self, stamp: int, state: UnicycleState) -> None:
        """
        Publish the own broadcast, stamped ``stamp`` ns.

        The pose always (the neighbours' input); the twist only while something
        subscribes to it (no agent does: it is for monitors and loggers).
        """
        self.pose_pub.publish(update_pose_stamped(self._pose_msg, state.x, state.y, state.phi,
                                                  stamp, self.scale))
        if self.twist_pub.get_subscription_count():
            self.twist_pub.publish(twist_stamped_msg(state.v, state.omega, self.scale, stamp,
                                                     self.frame_id))

    def step_core(self, t_ns: int, state: UnicycleState, scan,
                  up_to: Optional[int] = None) -> Command:
        """Zone-filter the inbox (up to ``up_to`` ns), step the core at ``t_ns``, publish."""
        self.deliver_broadcasts((state.x, state.y), up_to=up_to)
        cmd = self.agent.step(ns_to_seconds(t_ns), state, scan)
        self.steps += 1
        self._last_step_ns = t_ns
        self._last_cmd = cmd
        self._hold = ''
        self.publish_cmd(cmd.v, cmd.omega, t_ns)
        self.publish_status(t_ns, cmd)
        if cmd.mode != self._last_mode:
            self.get_logger().info('step %d (t = %.1f s): %s -> %s, heard %s' % (
                self.agent.step_count, ns_to_seconds(t_ns),
                'none' if self._last_mode is None else self._last_mode.name,
                cmd.mode.name, list(cmd.heard)))
            self._last_mode = cmd.mode
        return cmd

    def on_tick(self) -> None:
        """Free-running step: broadcast, zone filter, core step at t = now, cmd_vel."""
        self.release_link()
        now = self.get_clock().now().nanoseconds
        hold = self._stale()
        if hold:
            self._stop(hold, now)
            return
        jump = self._clock_jump(now)
        if not jump and self._last_tick_ns is not None:
            self.missed_periods += missed_periods(now - self._last_tick_ns, self.period)
        self._last_tick_ns = now
        if jump or self._jumped:
            if jump:
                self._restart(jump)
            self._jumped = False
            self._stop('clock jump', now)
            return
        odom_stamp, state = self._latest_odom
        self.publish_broadcast(odom_stamp, state)
        scan = self._latest_scan[1] if self._latest_scan is not None else None
        self.step_core(now, state, scan)

    def _clock_jump(self, now: int) -> str:
        """Return what is wrong when the node clock jumped since the last tick, else ''."""
        last = self._last_tick_ns
        if last is None:
            return ''
        if now < last:
            return 'the clock went back from %.3f s to %.3f s' % (
                ns_to_seconds(last), ns_to_seconds(now))
        limit = max(self._values['peer_max_age'], CLOCK_JUMP_PERIODS * self.period)
        if (now - last) * 1e-9 > limit:
            return 'the clock jumped ahead by %.3f s (more than %.3g s)' % (
                (now - last) * 1e-9, limit)
        return ''

    def advance_lockstep(self) -> None:
        """Lock-step: run every step whose odometry, scan and broadcasts have arrived."""
        while True:
            if self._pending is None:
                if not self._odom:
                    return
                stamp = min(self._odom)
                self._pending = stamp
                self._pending_since = self._steady_ns()
                self.publish_broadcast(stamp, self._odom[stamp])
            stamp = self._pending
            if not self._lockstep_complete(stamp):
                return
            self._lockstep_step(stamp)

    def _lockstep_complete(self, stamp: int) -> bool:
        return stamp in self._scans and \
            self._arrived.get(stamp, set()) >= set(self.neighbours)

    def _lockstep_missing(self, stamp: int) -> str:
        missing = []
        if stamp not in self._scans:
            missing.append('scan')
        absent = sorted(set(self.neighbours) - self._arrived.get(stamp, set()))
        if absent:
            missing.append('broadcasts of %s' % absent)
        return ', '.join(missing)

    def _lockstep_step(self, stamp: int) -> None:
        state = self._odom.pop(stamp)
        scan = self._scans.get(stamp)
        if scan is None and self._latest_scan is not None:
            scan = self._latest_scan[1]
        self.step_core(stamp, state, scan, up_to=stamp)
        self._pending = None
        for table in (self._odom, self._scans, self._arrived):
            for old in [s for s in table if s <= stamp]:
                del table[old]

    # ------------------------------------------------------------------ safety
    def _stale(self) -> str:
        """Return why the robot must hold ('' when odometry and scan are fresh)."""
        now = self._steady_ns()
        limit = self._values['watchdog_timeout'] * 1e9
        if self._latest_odom is None:
            return 'no odometry yet'
        if now - self._odom_wall > limit:
            return 'odometry stale'
        if self._latest_scan is None:
            return 'no scan yet'
        if now - self._scan_wall > limit:
            return 'scan stale'
        return ''

    def _stop(self, why: str, stamp: int) -> None:
        if why != self._hold:
            now = self._steady_ns()
            ages = ', '.join('%s %.1f s old' % (name, (now - wall) * 1e-9)
                             for name, wall in (('odometry', self._odom_wall),
                                                ('scan', self._scan_wall))
                             if wall is not None)
            self.get_logger().warn('holding, cmd_vel zero: %s%s' % (
                why, ' (%s)' % ages if ages else ''))
            self.watchdog_stops += 1
        self._hold = why
        self.publish_cmd(0.0, 0.0, stamp)
        self._check_topic_types()

    def _on_watchdog(self) -> None:
        if self.lockstep:
            if self._pending is not None:
                waited = (self._steady_ns() - self._pending_since) * 1e-9
                if waited > self._values['lockstep_timeout']:
                    self.lockstep_timeouts += 1
                    self.get_logger().warn(
                        'lock-step: no %s for t = %.3f s after %.1f s; stepping without'
                        % (self._lockstep_missing(self._pending),
                           ns_to_seconds(self._pending), waited))
                    self._lockstep_step(self._pending)
                    self.advance_lockstep()
            elif self._odom_wall is None or self._steady_ns() - self._odom_wall > 10e9:
                self._check_topic_types()
            return
        self.release_link()
        hold = self._stale()
        if hold:
            self._stop(hold, self.get_clock().now().nanoseconds)

    def _check_topic_types(self) -> None:
        """Warn when a topic of ours has endpoints of another message type."""
        now = self._steady_ns() * 1e-9
        if now - self._last_type_check < TYPE_CHECK_PERIOD:
            return
        self._last_type_check = now
        checks = ((self.odom_sub.topic_name, _TOPIC_TYPES['odom'],
                   self.get_publishers_info_by_topic, 'publishes'),
                  (self.scan_sub.topic_name, _TOPIC_TYPES['scan'],
                   self.get_publishers_info_by_topic, 'publishes'),
                  (self.cmd_pub.topic_name, 'geometry_msgs/msg/TwistStamped'
                   if self.cmd_vel_stamped else 'geometry_msgs/msg/Twist',
                   self.get_subscriptions_info_by_topic, 'subscribes'))
        for topic, wanted, info, verb in checks:
            others = sorted({e.topic_type for e in info(topic)} - {wanted})
            if others:
                hint = ' (set cmd_vel_stamped)' if topic == self.cmd_pub.topic_name else ''
                self.get_logger().warn('%s: another node %s %s, this node uses %s%s' % (
                    topic, verb, ', '.join(others), wanted, hint))

    # ------------------------------------------------------------------ output
    def publish_cmd(self, v: float, omega: float, stamp: int) -> None:
        """Publish a core command (v in core units/s) on cmd_vel, in SI."""
        if self.cmd_vel_stamped:
            self.cmd_pub.publish(twist_stamped_msg(v, omega, self.scale, stamp, self.frame_id))
        else:
            self.cmd_pub.publish(twist_msg(v, omega, self.scale))

    def links_ready(self) -> bool:
        """Return True when every endpoint this agent needs has matched its peer."""
        if self.odom_sub.get_publisher_count() < 1 or self.scan_sub.get_publisher_count() < 1:
            return False
        if any(sub.get_publisher_count() < 1 for sub in self.peer_subs.values()):
            return False
        if self.cmd_pub.get_subscription_count() < 1 or \
                self.status_pub.get_subscription_count() < 1:
            return False
        return self.pose_pub.get_subscription_count() >= self._expected_listeners

    def _publish_ready(self) -> None:
        if self.agent.step_count == 0:
            self.publish_status(0, None)

    def status_values(self, stamp: int, cmd: Optional[Command]) -> Dict[str, object]:
        """Return the values of the status message."""
        counters = self.agent.counters
        r = cmd.r if cmd is not None else math.inf
        return {
            'id': self.agent_id,
            'behaviour': self.agent.behaviour,
            'step': self.agent.step_count,
            'stamp_ns': stamp,
            't': ns_to_seconds(stamp),
            'r': self.scale.to_si(r) if math.isfinite(r) else math.inf,
            'heard': list(cmd.heard) if cmd is not None else [],
            'neighbours': list(self.neighbours),
            'backtracks': counters.backtracks,
            'disconnected_steps': counters.disconnected_steps,
            'dropped_in_zone': self.dropped_in_zone,
            'rejected': self.rejected,
            'peer_rejected': self.peer_rejected_text(),
            'link_dropped': self.link.dropped if self.link is not None else 0,
            'untrusted': sorted(self.untrusted),
            'untrusted_dropped': self.untrusted_dropped,
            'path_length': self.scale.to_si(counters.path_length),
            'v': self.scale.to_si(cmd.v) if cmd is not None else 0.0,
            'omega': float(cmd.omega) if cmd is not None else 0.0,
            'rule': cmd.rule if cmd is not None else 0,
            'missed_periods': self.missed_periods,
            'lockstep': self.lockstep,
            'ready': self.links_ready() if cmd is None else True,
            'hold': self._hold,
        }

    def publish_status(self, stamp: int, cmd: Optional[Command]) -> None:
        """Publish the status: mode name, step, t, r, heard ids and tallies."""
        mode = cmd.mode.name if cmd is not None else self.agent.mode.name
        level = DiagnosticStatus.OK
        if self._hold or self.untrusted or (
                cmd is not None and not cmd.heard and self.agent.step_count > 0):
            level = DiagnosticStatus.WARN
        self.status_pub.publish(update_status(self._status_msg, mode,
                                              self.status_values(stamp, cmd), level))

    def publish_stop(self) -> None:
        """Publish a zero cmd_vel (on the way out)."""
        self._hold = 'stopped'
        stamp = self._last_step_ns if self._last_step_ns is not None else 0
        if not self.lockstep:
            stamp = self.get_clock().now().nanoseconds
        self.publish_cmd(0.0, 0.0, stamp)

    def stop_robot(self, timeout_sec: float = 0.5) -> bool:
        """Publish a zero cmd_vel and wait (bounded) until it has been acknowledged."""
        self.publish_stop()
        return self.cmd_pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_sec * 1e9)))


# --------------------------------------------------------------------------- mains

def _probe(context, name: str, params: Dict[str, object]) -> Tuple[str, Dict[str, object]]:
    """Return the namespace and the values of ``params`` a node ``name`` would get."""
    probe = Node(name, context=context, start_parameter_services=False, enable_rosout=False)
    try:
        values = {}
        for key, default in params.items():
            try:
                values[key] = probe.declare_parameter(key, default).value
            except ParameterException:
                values[key] = default
        return probe.get_namespace(), values
    finally:
        probe.destroy_node()


def stop_robots(nodes: Sequence[AgentNode], timeout_sec: float = 0.5) -> bool:
    """
    Publish zero on every node's cmd_vel, then wait for the acks (shared deadline).

    The zero goes out at once; the wait lets the reliable writer resend it if it
    was lost.  Fast DDS acknowledges on its heartbeat, which can take longer
    than the deadline: then the process exits anyway (exit within 2 s matters
    more) and the caller logs it at debug level.
    """
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    for node in nodes:
        node.publish_stop()
    deadline = steady.now().nanoseconds + int(timeout_sec * 1e9)
    acked = True
    for node in nodes:
        left = max(deadline - steady.now().nanoseconds, 0)
        acked = node.cmd_pub.wait_for_all_acked(Duration(nanoseconds=left)) and acked
    return acked


def _run(nodes: Sequence[AgentNode], executor_kind: str, context,
         request: ShutdownRequest) -> None:
    executor = make_executor(executor_kind, context)
    try:
        for node in nodes:
            executor.add_node(node)
        spin_until_shutdown(executor, request, context)
    finally:
        if not stop_robots(nodes):
            nodes[0].get_logger().debug('a zero cmd_vel was not acknowledged in time')
        if request.requested:
            nodes[0].get_logger().info('%s: zero cmd_vel sent, shutting down'
                                       % request.signal_name)
        executor.shutdown()


def main(args=None) -> int:
    """Run one agent node (``ros2 run consensus_agent agent``); return the exit status."""
    if refuse_insecure('agent', args):
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    request = ShutdownRequest().install()
    node = None
    try:
        namespace, probed = _probe(context, NODE_NAME, {'id': 0})
        kwargs = {}
        if namespace == '/' and isinstance(probed['id'], int) and probed['id'] >= 1:
            kwargs['namespace'] = robot_namespace(probed['id'])
        try:
            node = AgentNode(**kwargs)
        except ConfigError:
            return 2
        _run([node], node.executor_kind, context, request)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        request.restore()
        rclpy.try_shutdown()
    return 0


def _parse_ids(text: str) -> List[int]:
    try:
        ids = [int(part) for part in text.replace(' ', '').split(',') if part]
    except ValueError:
        raise ValueError('--ids: expected ids like 1,2,3, got %r' % text) from None
    if not ids or any(i < 1 for i in ids) or len(set(ids)) != len(ids):
        raise ValueError('--ids: expected distinct ids >= 1, got %r' % text)
    return ids


def fleet_main(args=None) -> int:
    """
    Run several agent nodes in one process and one executor (``fleet``).

    ``fleet [--ids 1,2,3] [--executor events|single] --ros-args -p scenario:=...``
    Ids come from ``--ids``, else the parameter ``ids`` of a node named
    ``fleet``, else every robot of the scenario.  Each agent runs in
    ``/robot<id>``; the other ROS arguments apply to all of them.
    """
    import argparse

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='fleet', description='Host several consensus agents in one process.')
    parser.add_argument('--ids', help='robot ids, e.g. 1,2,3 (default: all of the scenario)')
    parser.add_argument('--executor', choices=EXECUTORS, default=None,
                        help='executor (default: the parameter executor, else events)')
    options = parser.parse_args(remove_ros_args(argv)[1:])
    if refuse_insecure('fleet', argv):
        return 2
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    request = ShutdownRequest().install()
    nodes: List[AgentNode] = []
    status = 0
    try:
        _, probed = _probe(context, 'fleet', {'ids': [0], 'scenario': DEFAULT_SCENARIO,
                                              'executor': 'events'})
        try:
            if options.ids:
                ids = _parse_ids(options.ids)
            elif probed['ids'] != [0] and isinstance(probed['ids'], list):
                ids = _parse_ids(','.join(str(i) for i in probed['ids']))
            else:
                ids = [r.id for r in load_scenario(probed['scenario']).robots]
        except (ValueError, ScenarioError) as exc:
            print('fleet: error: %s' % exc, file=sys.stderr)
            return 2
        kind = options.executor or probed['executor']
        if kind not in EXECUTORS:
            print('fleet: error: executor %r is not one of %s' % (kind, ', '.join(EXECUTORS)),
                  file=sys.stderr)
            return 2
        try:
            for i in ids:
                nodes.append(AgentNode(
                    namespace=robot_namespace(i), context=context,
                    parameter_overrides=[Parameter('id', Parameter.Type.INTEGER, i)]))
        except ConfigError:
            status = 2
            return status
        nodes[0].get_logger().info('fleet: agents %s in one process, %s executor'
                                   % (ids, kind))
        _run(nodes, kind, context, request)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        request.restore()
        rclpy.try_shutdown()
    return status


__all__ = ['AgentNode', 'ConfigError', 'fleet_main', 'main', 'stop_robots',
           'zones_from_yaml', 'zones_to_yaml']


if __name__ == '__main__':
    sys.exit(main())
