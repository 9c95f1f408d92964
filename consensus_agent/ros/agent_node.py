"""
The consensus agent node: one robot's rclpy shell around the algorithm core.

``ros2 run consensus_agent agent --ros-args -p id:=1 -r __ns:=/robot1``

Wiring only: odometry, scan and the neighbours' broadcasts come in as
messages, are converted to core units (:mod:`consensus_agent.ros.messages`)
and handed to the core's policies, each a small ROS-free class with its own
tests: the peer filter (:class:`consensus_agent.peer_filter.PeerFilter`),
peer trust (:class:`consensus_agent.peer_trust.PeerTrust`), the emulated link
(:class:`consensus_agent.link_emulation.LinkEmulator`), the zone filter
(:func:`consensus_agent.group.open_links`), the lock-step gate
(:class:`consensus_agent.lockstep.LockstepGate`), sensor freshness
(:class:`consensus_agent.freshness.SensorFreshness`), the clock-jump rule
(:class:`consensus_agent.clock_jump.ClockJumpRule`), the behaviour itself
(:class:`consensus_agent.behaviours.Agent`) and the status content
(:mod:`consensus_agent.status`).  Out go ``cmd_vel``, the own broadcast and a
status.  Parameters are declared from :data:`consensus_agent.parameters.AGENT_PARAMETERS`
and turned into the core's configuration by
:class:`consensus_agent.agent_config.AgentConfig`.

Free-running (default, real robots): a timer at ``period`` on the node clock
(sim time with ``use_sim_time``) publishes the own broadcast from the latest
odometry, passes the received broadcasts through the zone filter, steps the
core at t = now and publishes ``cmd_vel``.  A watchdog on the steady clock
(it fires even when /clock stops) commands zero while a sensor is stale.

Lock-step (``lockstep:=true``, with the simulator node in lock-step): the step
for sample time t runs once the gate holds the odometry, the scan and every
neighbour's broadcast stamped t; that is the batch simulator's order of
events, so a lock-step run reproduces its trajectories.

The reference (topics, every parameter, the fault rules) is ``docs/nodes.md``
and ``docs/safety.md``.  Exit status: 0 on SIGINT/SIGTERM (after a zero
``cmd_vel`` went out), 2 on a bad parameter or scenario (one error line), 2
when security is asked for but cannot be enforced.
"""

import functools
import importlib
import math
import sys
from typing import Dict, List, Optional, Tuple

from consensus_agent import compiled
from consensus_agent.agent_config import (AgentConfig, clock_jump_limit, id_problem,
                                          neighbours_problem, speed_scale)
from consensus_agent.behaviours import Agent, Command, Mode
from consensus_agent.clock_jump import CLOCK_JUMP_PERIODS, ClockJumpRule
from consensus_agent.clock_skew import ClockSkew, is_clock, skew_warning
from consensus_agent.fleet_control import FleetControl, STOPPED, WAITING
from consensus_agent.frames import (frame_name, OdometryResetRule, Pose2D, PoseSource)
from consensus_agent.freshness import SensorFreshness
from consensus_agent.geometry import PolygonSet
from consensus_agent.inbox import deliver, Inbox
from consensus_agent.laser import beam_angles
from consensus_agent.link_emulation import LinkEmulation, LinkEmulator
from consensus_agent.lockstep import DUPLICATE, LockstepGate, WENT_BACK
from consensus_agent.model import UnicycleState
from consensus_agent.parameters import (AGENT_PARAMETERS, BUMPER_TYPES, EXECUTORS, PEER_QOS,
                                        POSE_SOURCES)
from consensus_agent.peer_filter import PeerFilter, REASONS
from consensus_agent.peer_trust import BECAME_UNTRUSTED, PeerTrust, TRUSTED_AGAIN
from consensus_agent.ros.executors import run_nodes_main
from consensus_agent.ros.messages import (
    degenerate_angles, ns_to_seconds, pose_stamped_msg, position_from_pose, quaternion_to_yaw,
    scan_from_msg, stamp_ns,
    state_from_odometry, status_msg, twist_msg, twist_stamped_msg, update_pose_stamped,
    update_status)
from consensus_agent.ros.node_base import ConfigError, ConfiguredNode
from consensus_agent.ros.topics import (base_frame, DIAGNOSTICS_TOPIC, FLEET_QOS,
                                        FLEET_START_TOPIC, FLEET_STOP_TOPIC, peer_qos,
                                        POSE_TOPIC, robot_namespace, SENSOR_QOS, STATE_QOS,
                                        STATUS_TOPIC, TWIST_TOPIC, WORLD_FRAME)
from consensus_agent.status import (agent_status_level, agent_status_values, counts_text,
                                    nearest_text, parse_ids, ShellTallies)
from consensus_agent.units import readable
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidTopicNameException
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool, Header

NODE_NAME = 'agent'
#: Steady-clock period of the watchdog / lock-step timeout check, s.
WATCHDOG_PERIOD = 0.05
#: How often the start-up status is published before the first step, s.
READY_PERIOD = 0.2
#: How often topic types are checked for a mismatch (wrong message type), s.
TYPE_CHECK_PERIOD = 5.0
_TOPIC_TYPES = {'odom': 'nav_msgs/msg/Odometry', 'scan': 'sensor_msgs/msg/LaserScan'}
#: Peer-filter reasons that make a broadcast's stamp untrustworthy (lock-step
#: then does not count it as arrived for that stamp).
_STAMP_REASONS = frozenset({'not_finite', 'zero_stamp', 'stale', 'future'})
#: How often the publishers of each neighbour's broadcast topic are counted, s.
PUBLISHER_CHECK_PERIOD = 1.0
#: Minimum interval between two warnings about rejected broadcasts, s.
REJECT_LOG_PERIOD = 1.0
#: Parameters that change the core's configuration when set at run time.
_CORE_PARAMETERS = ('behaviour', 'neighbours', 'period', 'ccr', 'accel', 'decel', 'v_max',
                    'b1', 'b2', 'phi_b', 'link_delay', 'processing_delay', 'no_comm_zones',
                    'scan_flipped', 'lockstep_timeout', 'watchdog_timeout', 'peer_max_age',
                    'peer_max_future', 'peer_jump_tolerance', 'clock_skew_warn',
                    'speed_scale')
_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
#: Message types of the pose_source topic.
POSE_TYPES = {'PoseWithCovarianceStamped': PoseWithCovarianceStamped, 'PoseStamped': PoseStamped}


class AgentNode(ConfiguredNode):
    """One consensus agent: odometry, scan and peers' broadcasts in, cmd_vel out."""

    PARAMETERS = AGENT_PARAMETERS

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
            '%s, %d no-comm zone(s), cmd_vel %s on %s, pose source %s, broadcasts %s' % (
                self.agent_id, self.get_fully_qualified_name(), self.get_namespace(),
                self.scenario.name, self.agent.behaviour, list(self.neighbours), self.period,
                'lock-step' if self.lockstep else 'free-running', len(self.zones),
                'TwistStamped' if self.cmd_vel_stamped else 'Twist', self.cmd_pub.topic_name,
                self.pose_source.setting, self.peer_qos_name))
        if not self.use_laser:
            self.get_logger().info('no laser (use_laser false): obstacle avoidance is off, '
                                   'only the odometry is watched for freshness')

    def _declare_and_load(self) -> None:
        scenario = self.declare_scenario()
        agent_id = self.declare_spec('id')
        problem = id_problem(agent_id, scenario)
        if problem:
            raise ConfigError(problem)
        self.agent_id = agent_id
        self.config = AgentConfig(scenario, agent_id, self.scale)
        robot = scenario.robots[agent_id - 1]
        self.config.defaults['start_pose'] = [readable(self.scale.to_si(robot.x)),
                                              readable(self.scale.to_si(robot.y)),
                                              float(robot.heading)]
        self.config.defaults['use_laser'] = robot.laser
        values = {}
        for spec in AGENT_PARAMETERS:
            if spec.name not in ('scenario', 'id'):
                values[spec.name] = self.declare_spec(
                    spec.name, self.config.defaults.get(spec.name, spec.default))
        self.cmd_vel_stamped = values['cmd_vel_stamped']
        self.use_laser = values['use_laser']
        self.pose_topic = values['pose_topic']
        self.pose_topic_type = values['pose_topic_type']
        self.pose_source = self._pose_source(values)
        if values['peer_qos'] not in PEER_QOS:
            raise ConfigError("parameter 'peer_qos': %r is not one of %s" % (
                values['peer_qos'], ', '.join(PEER_QOS)))
        self._peer_qos = peer_qos(values['peer_qos'], values['peer_deadline'])
        self.peer_qos_name = values['peer_qos']
        self.motors_topic = values['motors_topic']
        self.bumper_topic = values['bumper_topic']
        self.bumper_msg_type = self._bumper_type(values['bumper_type']) \
            if self.bumper_topic else None
        if values['wait_for_start'] and values['lockstep']:
            raise ConfigError('parameter wait_for_start: a lock-step run starts with the '
                              "simulator's first sample; wait_for_start is for free-running "
                              'robots')
        self.fleet = FleetControl(values['wait_for_start'], values['start_max_age'])
        self.odom_topic = values['odom_topic']
        self.scan_topic = values['scan_topic']
        self.rear_scan_topic = values['rear_scan_topic']
        self.cmd_vel_topic = values['cmd_vel_topic']
        self.peer_pose_topic = values['peer_pose_topic']
        self.lockstep = values['lockstep']
        self.executor_kind = values['executor']
        self.link_emulation = self._emulation(values)
        if self.executor_kind not in EXECUTORS:
            raise ConfigError("parameter 'executor': %r is not one of %s" % (
                self.executor_kind, ', '.join(EXECUTORS)))
        if '{id}' not in self.peer_pose_topic:
            raise ConfigError("parameter 'peer_pose_topic': %r has no {id} placeholder"
                              % self.peer_pose_topic)
        neighbours = tuple(values['neighbours'])
        problem = neighbours_problem(agent_id, neighbours)
        if problem:
            raise ConfigError("parameter 'neighbours': " + problem)
        self.neighbours = neighbours
        self._values = {name: values[name] for name in _CORE_PARAMETERS}
        try:
            params, behaviour, zones = self.config.core(self._values, neighbours)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.period = params.period
        laser = scenario.laser
        self._beam_angles = beam_angles(laser.beams, laser.fov)
        self.agent = Agent(agent_id, neighbours, behaviour, params)
        self.peer_filter = PeerFilter(self.config.filter_params(params, self._values))
        self.link = LinkEmulator(self.link_emulation) if self.link_emulation.active else None
        sensors = ('odometry',) + (('scan',) if self.use_laser else ()) + \
            (('rear scan',) if scenario.laser.rear and self.use_laser else ())
        self.freshness = SensorFreshness(self._values['watchdog_timeout'], sensors)
        self.clock_rule = ClockJumpRule(self.period)
        self._apply(params, behaviour, zones)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

    def _emulation(self, values: Dict) -> LinkEmulation:
        silent = values['emulate_silent_peers']
        try:
            silent_ids = frozenset(parse_ids(silent))
        except ValueError:
            raise ConfigError("parameter 'emulate_silent_peers': expected ids like 2,4, "
                              'got %r' % silent) from None
        emulation = LinkEmulation(drop_probability=values['emulate_drop'],
                                  delay_s=values['emulate_delay'],
                                  jitter_s=values['emulate_jitter'],
                                  silent_peers=silent_ids, seed=values['emulate_seed'])
        if emulation.active and self.lockstep:
            raise ConfigError('parameters emulate_*: a link emulation needs free-running '
                              'mode (lockstep:=false)')
        return emulation

    def _bumper_type(self, name: str):
        if name not in BUMPER_TYPES:
            raise ConfigError("parameter 'bumper_type': %r is not one of %s" % (
                name, ', '.join(BUMPER_TYPES)))
        if name == 'std_msgs/msg/Bool':
            return Bool
        package = name.split('/')[0]
        try:
            return getattr(importlib.import_module(package + '.msg'), name.split('/')[-1])
        except (ImportError, AttributeError):
            raise ConfigError(
                "parameter 'bumper_type': %s needs the %s package's messages where the agent "
                'runs (source its workspace), or relay the bumpers to a std_msgs/msg/Bool '
                'topic' % (name, package)) from None

    def _pose_source(self, values: Dict) -> PoseSource:
        setting = values['pose_source']
        if setting not in POSE_SOURCES:
            raise ConfigError("parameter 'pose_source': %r is not one of %s" % (
                setting, ', '.join(POSE_SOURCES)))
        start = values['start_pose']
        if len(start) != 3 or not all(math.isfinite(v) for v in start):
            raise ConfigError("parameter 'start_pose': expected [x, y, yaw] in m and rad, "
                              'got %r' % (list(start),))
        if values['pose_topic_type'] not in POSE_TYPES:
            raise ConfigError("parameter 'pose_topic_type': %r is not one of %s" % (
                values['pose_topic_type'], ', '.join(POSE_TYPES)))
        return PoseSource(setting, Pose2D(self.scale.from_si(start[0]),
                                          self.scale.from_si(start[1]), float(start[2])))

    def _apply(self, params, behaviour: str, zones: tuple) -> None:
        """Put a configuration into effect (at start and after a parameter change)."""
        self.agent.params = params
        self.agent.behaviour = behaviour
        self.zones = zones
        self.zone_set = PolygonSet(zones)
        self.scan_flipped = bool(self._values['scan_flipped'])
        self.peer_filter.params = self.config.filter_params(params, self._values)
        self.freshness.timeout_s = float(self._values['watchdog_timeout'])
        self.clock_rule.max_gap_s = clock_jump_limit(self._values, self.period,
                                                     CLOCK_JUMP_PERIODS)

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for p in parameters:
            if p.name in values:
                values[p.name] = p.value
        try:
            self.config.core(values, self.neighbours)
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
        self._apply(*self.config.core(self._values, self.neighbours))
        self.get_logger().info('parameters changed: %s' % ', '.join(
            '%s=%r' % (name, self._values[name]) for name in touched))

    # ------------------------------------------------------------------ endpoints
    def _make_endpoints(self) -> None:
        self.frame_id = base_frame(self.agent_id)
        try:
            self.cmd_pub = self.create_publisher(
                TwistStamped if self.cmd_vel_stamped else Twist, self.cmd_vel_topic, STATE_QOS)
            self.pose_pub = self.create_publisher(PoseStamped, POSE_TOPIC, self._peer_qos)
            self.twist_pub = self.create_publisher(TwistStamped, TWIST_TOPIC, STATE_QOS)
            self.status_pub = self.create_publisher(DiagnosticStatus, STATUS_TOPIC, STATE_QOS)
            self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                         STATE_QOS)
            self.odom_sub = self.create_subscription(Odometry, self.odom_topic,
                                                     self.on_odom, STATE_QOS)
            self.scan_sub = None
            if self.use_laser:
                self.scan_sub = self.create_subscription(LaserScan, self.scan_topic,
                                                         self.on_scan, SENSOR_QOS)
            self.pose_sub = None
            if self.pose_source.setting == 'topic':
                self.pose_sub = self.create_subscription(
                    POSE_TYPES[self.pose_topic_type], self.pose_topic, self.on_map_pose,
                    STATE_QOS)
            self.rear_sub = None
            if self.scenario.laser.rear and self.use_laser:
                self.rear_sub = self.create_subscription(LaserScan, self.rear_scan_topic,
                                                         self.on_rear_scan, SENSOR_QOS)
            self.fleet_subs = (
                self.create_subscription(Header, FLEET_START_TOPIC, self.on_fleet_start,
                                         FLEET_QOS),
                self.create_subscription(Header, FLEET_STOP_TOPIC, self.on_fleet_stop,
                                         FLEET_QOS))
            self.motors_sub = None
            if self.motors_topic:
                self.motors_sub = self.create_subscription(Bool, self.motors_topic,
                                                           self.on_motors, STATE_QOS)
            self.bumper_sub = None
            if self.bumper_topic:
                self.bumper_sub = self.create_subscription(
                    self.bumper_msg_type, self.bumper_topic, self.on_bumper, STATE_QOS)
            self.peer_subs = {
                j: self.create_subscription(
                    PoseStamped, self.peer_pose_topic.format(id=j),
                    functools.partial(self.on_peer_pose, j), self._peer_qos,
                    event_callbacks=SubscriptionEventCallbacks(
                        deadline=functools.partial(self._on_deadline, j))
                    if self._peer_qos.deadline.nanoseconds > 0 else None)
                for j in self.neighbours}
        except (ValueError, TypeError, InvalidTopicNameException) as exc:
            raise ConfigError('bad topic name: %s' % exc) from None
        self._pose_msg = pose_stamped_msg(0.0, 0.0, 0.0, 0, self.scale)
        self._status_msg = status_msg(self.get_fully_qualified_name(),
                                      'robot%d' % self.agent_id, '', {})
        self._diagnostics_msg = DiagnosticArray(status=[self._status_msg])
        self._diagnostic_level = None
        # What the agent has seen, cached by the callbacks.
        self.latest_odom: Optional[Tuple[int, UnicycleState]] = None
        self.latest_scan: Optional[Tuple[int, tuple]] = None
        self.latest_rear: Optional[Tuple[int, tuple]] = None
        self.inbox = Inbox()
        self.gate = LockstepGate(self.neighbours, self.freshness.sensors[1:])
        self.trust = PeerTrust()
        self.tallies = ShellTallies()
        self._jumped = False                               # a jump seen between ticks
        self.last_cmd: Optional[Command] = None
        self._last_mode: Optional[Mode] = None
        self.hold = ''
        self.fault = ''                 # a reason to hold for good (frames, an odometry reset)
        self._said_degenerate = False
        self.deadline_missed: Dict[int, int] = {}
        self.skew = ClockSkew()
        self.clock_rejected = 0
        self._skew_warned: Dict[int, float] = {}
        limits = self.agent.params.limits
        self.odom_reset = OdometryResetRule(
            2.0 * max(abs(limits.v_max), abs(limits.v_min)),
            self.scale.from_si(self._values['peer_jump_tolerance']))
        self._last_type_check = -math.inf
        self._expected_listeners = sum(
            1 for i in range(self.scenario.n)
            if i != self.agent_id - 1 and self.scenario.adjacency[i][self.agent_id - 1])
        self._watchdog = self.create_timer(WATCHDOG_PERIOD, self._on_watchdog,
                                           clock=self._steady)
        self._ready_timer = self.create_timer(READY_PERIOD, self._publish_ready,
                                              clock=self._steady)
        self._publisher_timer = self.create_timer(PUBLISHER_CHECK_PERIOD,
                                                  self.check_publishers, clock=self._steady)
        self._tick_timer = None
        self._start_timer = None
        if not self.lockstep:
            self._tick_timer = self.create_timer(self.period, self.on_tick)

    # ------------------------------------------------------------------ callbacks
    def _steady_ns(self) -> int:
        return self._steady.now().nanoseconds

    def on_odom(self, msg: Odometry) -> None:
        """Take an odometry sample into map (the pose source); in lock-step, try to step."""
        raw = state_from_odometry(msg, self.scale)
        if raw is None:
            self._reject('odometry')
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp == 0 and not self.lockstep:
            stamp = self.get_clock().now().nanoseconds
        problem = self.pose_source.check(msg.header.frame_id)
        if not problem and not self.lockstep:
            problem = self.odom_reset.check(ns_to_seconds(stamp), raw.x, raw.y)
        if problem:
            self._fault(problem)
            return
        state = self.pose_source.map_state(ns_to_seconds(stamp), raw)
        if state is None:
            return                      # pose_source topic: no map pose yet
        self.latest_odom = (stamp, state)
        self.freshness.seen('odometry', self._steady_ns())
        if self.lockstep:
            last = self.gate.last_step
            taken = self.gate.add_sample(stamp, state)
            if taken == DUPLICATE:
                return
            if taken == WENT_BACK:
                self._restart('odometry stamped %.3f s, before the last step (%.3f s)'
                              % (ns_to_seconds(stamp), ns_to_seconds(last)))
                self.gate.add_sample(stamp, state)
            self.advance_lockstep()

    def on_scan(self, msg: LaserScan) -> None:
        """Cache a laser scan (ranges in core units)."""
        scan = scan_from_msg(msg, self.scale, self.scan_flipped, self._beam_angles)
        if scan is None:
            self._reject('scan')
            return
        if degenerate_angles(msg) and not self._said_degenerate:
            self._said_degenerate = True
            self.get_logger().warn(
                '%s: angle_min %g = angle_max %g (as rosaria2 publishes a SICK LMS2xx): '
                "taking the scenario's beams, %d over %g deg centred on the heading%s" % (
                    self.scan_sub.topic_name, msg.angle_min, msg.angle_max,
                    len(self._beam_angles), math.degrees(self.scenario.laser.fov),
                    '' if len(msg.ranges) == len(self._beam_angles) else
                    ' - but the scan has %d readings: rejected' % len(msg.ranges)))
        stamp = stamp_ns(msg.header.stamp)
        self.latest_scan = (stamp, scan)
        self.freshness.seen('scan', self._steady_ns())
        if self.lockstep:
            self.gate.add_reading('scan', stamp, scan)
            self.advance_lockstep()

    def _on_deadline(self, peer_id: int, event) -> None:
        """Count a neighbour's missed broadcast deadline (QoS event)."""
        self.deadline_missed[peer_id] = self.deadline_missed.get(peer_id, 0) + 1
        self.get_logger().warn('robot %d: no broadcast within the %g s deadline (%d so far)'
                               % (peer_id, self._peer_qos.deadline.nanoseconds * 1e-9,
                                  event.total_count), throttle_duration_sec=5.0)

    def on_map_pose(self, msg) -> None:
        """Take a map pose of the pose topic (PoseStamped or PoseWithCovarianceStamped)."""
        pose = msg.pose.pose if hasattr(msg.pose, 'pose') else msg.pose
        p, q = pose.position, pose.orientation
        if not all(math.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)):
            self._reject('map pose')
            return
        if frame_name(msg.header.frame_id) != WORLD_FRAME:
            self._fault('the pose topic %s is in frame %r, not %r' % (
                self.pose_sub.topic_name, msg.header.frame_id, WORLD_FRAME))
            return
        self.pose_source.fix(ns_to_seconds(stamp_ns(msg.header.stamp)),
                             Pose2D(self.scale.from_si(p.x), self.scale.from_si(p.y),
                                    quaternion_to_yaw(q)))

    def _fault(self, why: str) -> None:
        """Hold for good (zero cmd_vel, status ERROR) and say why, once."""
        if why != self.fault:
            self.get_logger().error('holding for good, cmd_vel zero: %s' % why)
        self.fault = why
        self.hold = why

    # ------------------------------------------------------------------ the fleet
    def _now_s(self) -> float:
        return ns_to_seconds(self.get_clock().now().nanoseconds)

    def _say(self, event) -> None:
        if event.log and event.warn:
            self.get_logger().warn(event.log)
        elif event.log:
            self.get_logger().info(event.log)

    def on_fleet_start(self, msg: Header) -> None:
        """Take the fleet's start: step 1 at its stamp, on this robot's clock."""
        stamp = ns_to_seconds(stamp_ns(msg.stamp))
        before = self.fleet.start_at
        self._say(self.fleet.on_start(stamp, self._now_s()))
        if self.fleet.start_at != before and not self.lockstep:
            self._schedule_start(self.fleet.start_at)

    def _schedule_start(self, start_s: float) -> None:
        """Restart the control timer at the start time, so that step 1 is at that time."""
        if self._start_timer is not None:
            self.destroy_timer(self._start_timer)
            self._start_timer = None
        delay = start_s - self._now_s()
        if delay <= 0.0:
            return                      # a late robot joins at its next tick
        self._start_timer = self.create_timer(delay, self._on_start_time)

    def _on_start_time(self) -> None:
        self.destroy_timer(self._start_timer)
        self._start_timer = None
        self.destroy_timer(self._tick_timer)
        self._tick_timer = self.create_timer(self.period, self.on_tick)
        self.on_tick()

    def on_fleet_stop(self, msg: Header) -> None:
        """Take the fleet's stop: hold at once (zero cmd_vel) until a later start."""
        self._say(self.fleet.on_stop(ns_to_seconds(stamp_ns(msg.stamp)), self._now_s()))
        if self.fleet.state(self._now_s()) == STOPPED:
            self._stop('fleet stop', self.get_clock().now().nanoseconds)

    def on_motors(self, msg: Bool) -> None:
        """Take the base's motors state: off holds the robot at once."""
        self._say(self.fleet.on_motors(bool(msg.data)))
        if not msg.data:
            self._stop('motors off', self.get_clock().now().nanoseconds)

    def on_bumper(self, msg) -> None:
        """Take a bumper state (rosaria2's BumperState or a Bool): a hit holds at once."""
        if isinstance(msg, Bool):
            front, rear = [bool(msg.data)], []
        else:
            front, rear = list(msg.front_bumpers), list(msg.rear_bumpers)
        event = self.fleet.on_bumper(front, rear, self._now_s())
        if event.log:
            self.get_logger().error(event.log)
        if self.fleet.bumped_at is not None:
            self._stop('bumper hit (%s)' % self.fleet.bumper_text,
                       self.get_clock().now().nanoseconds)

    def fleet_hold(self) -> str:
        """Return why the fleet rules hold this robot now ('' when it may step)."""
        return self.fleet.hold_reason(self._now_s())[0]

    def on_rear_scan(self, msg: LaserScan) -> None:
        """Cache a scan of the rear scanner (its angles: 0 is straight behind)."""
        scan = scan_from_msg(msg, self.scale, False, self._beam_angles)
        if scan is None:
            self._reject('rear scan')
            return
        stamp = stamp_ns(msg.header.stamp)
        self.latest_rear = (stamp, scan)
        self.freshness.seen('rear scan', self._steady_ns())
        if self.lockstep:
            self.gate.add_reading('rear scan', stamp, scan)
            self.advance_lockstep()

    def on_peer_pose(self, peer_id: int, msg: PoseStamped) -> None:
        """Take neighbour ``peer_id``'s broadcast, through the emulated link if any."""
        if not self.trust.trusted(peer_id):
            self.tallies.untrusted_dropped += 1
            return
        if not self.lockstep:
            now_ns = self.get_clock().now().nanoseconds
            self.skew.observe(peer_id, ns_to_seconds(stamp_ns(msg.header.stamp)),
                              ns_to_seconds(now_ns))
            jump = self.clock_rule.jump(now_ns)
            if jump:                    # before the filter judges it by the old clock
                self._restart(jump)
                self._jumped = True
                self.clock_rule.last_tick = now_ns
        if self.link is None:
            self.accept_peer_pose(peer_id, msg)
            return
        now = ns_to_seconds(self.get_clock().now().nanoseconds)
        self.link.offer(peer_id, (peer_id, msg), now)
        self.release_link()

    def check_publishers(self) -> Dict[int, List[str]]:
        """Count the publishers of every neighbour's broadcast; return the untrusted ones."""
        self._warn_skew()
        self.publish_diagnostics()
        for j, sub in self.peer_subs.items():
            names = ['%s/%s' % (i.node_namespace.rstrip('/'), i.node_name)
                     for i in self.get_publishers_info_by_topic(sub.topic_name)]
            change = self.trust.update(j, names)
            if change == BECAME_UNTRUSTED:
                self.get_logger().warn(
                    '%s has %d publishers (%s): not trusting robot %d until there is one '
                    'again' % (sub.topic_name, len(names), ', '.join(sorted(names)), j))
            elif change == TRUSTED_AGAIN:
                self.peer_filter.forget(j)
                self.get_logger().info('%s has %d publisher(s) again: trusting robot %d'
                                       % (sub.topic_name, len(names), j))
        return dict(self.trust.untrusted)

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
        if reason is None:
            xy = position_from_pose(msg, self.scale)
            self.inbox.add(peer_id, stamp, xy[0], xy[1])
        else:
            self._reject_peer(peer_id, reason, stamp)
        if self.lockstep and (reason is None or reason not in _STAMP_REASONS):
            self.gate.add_arrival(stamp, peer_id)
            self.advance_lockstep()

    def filter_now(self) -> Optional[float]:
        """Return the receiver's clock for the peer filter (s), None if not known yet."""
        if self.lockstep:
            return ns_to_seconds(self.latest_odom[0]) if self.latest_odom is not None \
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
        self.tallies.rejected += 1
        offset = self.skew.offset(peer_id)
        if is_clock(reason, offset, self._values['peer_max_age'],
                    self._values['peer_max_future']):
            # Not the radio: this neighbour's clock is off by more than the limits.
            self.clock_rejected += 1
            self.get_logger().warn(
                'rejected a broadcast of robot %d stamped %.3f s: %s, because of the clock, '
                'not the radio: %s' % (peer_id, ns_to_seconds(stamp), reason,
                                       skew_warning(peer_id, offset, 0.0)),
                throttle_duration_sec=REJECT_LOG_PERIOD)
            return
        self.get_logger().warn(
            'rejected a broadcast of robot %d stamped %.3f s: %s (so far %s)' % (
                peer_id, ns_to_seconds(stamp), reason, self.peer_rejected_text()),
            throttle_duration_sec=REJECT_LOG_PERIOD)

    def peer_rejected_text(self) -> str:
        """
        Return the rejected broadcasts by reason, e.g. ``jump=2,stale=1,clock=40``.

        ``clock`` counts, among the stale and future ones, those a neighbour's
        clock skew explains.
        """
        text = counts_text(self.peer_filter.rejected, REASONS)
        if self.clock_rejected:
            text += ('%sclock=%d' % (',' if text else '', self.clock_rejected))
        return text

    def skewed(self) -> List[int]:
        """Return the neighbours whose clock is off by more than ``clock_skew_warn``."""
        limit = self._values['clock_skew_warn']
        return [j for j, off in self.skew.offsets().items() if abs(off) > limit]

    def _warn_skew(self) -> None:
        """Warn (once per neighbour and level) when a clock is skewed beyond the limit."""
        limit = self._values['clock_skew_warn']
        for j, off in self.skew.offsets().items():
            warning = skew_warning(j, off, limit)
            if warning and round(off, 1) != self._skew_warned.get(j):
                self._skew_warned[j] = round(off, 1)
                self.get_logger().warn(warning)

    def _reject(self, what: str) -> None:
        self.tallies.rejected += 1
        self.get_logger().warn('rejected a %s with non-finite values (%d so far)'
                               % (what, self.tallies.rejected), throttle_duration_sec=5.0)

    def _restart(self, why: str) -> None:
        """Forget everything after a jump back in time (a new simulation run)."""
        self.get_logger().warn('%s: starting over' % why)
        self.agent.reset()
        self.peer_filter.forget()
        if self.link is not None:
            self.link.clear()
        self.gate.clear()
        self.inbox.clear()
        self.odom_reset.last = None
        self._last_mode = None
        self.tallies.steps = 0

    # ------------------------------------------------------------------ the step
    def deliver_broadcasts(self, own_xy: Tuple[float, float],
                           up_to: Optional[int] = None) -> int:
        """
        Pass cached broadcasts stamped no later than ``up_to`` ns to the core.

        Through the batch simulator's zone test (:func:`consensus_agent.inbox.deliver`);
        returns how many were delivered, counts the ones a zone dropped.
        """
        delivered, dropped = deliver(self.agent, self.zone_set, own_xy,
                                     self.inbox.take(up_to))
        self.tallies.dropped_in_zone += dropped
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
                  up_to: Optional[int] = None, rear=None) -> Command:
        """Zone-filter the inbox (up to ``up_to`` ns), step the core at ``t_ns``, publish."""
        self.deliver_broadcasts((state.x, state.y), up_to=up_to)
        cmd = self.agent.step(ns_to_seconds(t_ns), state, scan, rear)
        self.tallies.steps += 1
        self.last_cmd = cmd
        self.hold = ''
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
        hold = self.fault or self.freshness.hold_reason(self._steady_ns()) or self.fleet_hold()
        if hold:
            if self.fleet.state(ns_to_seconds(now)) == WAITING and self.latest_odom and \
                    not self.fault:
                self.publish_broadcast(*self.latest_odom)    # STARTUP: seen, not stepping
            self._stop(hold, now)
            self.publish_status(now, None)      # the hold and its reason, every period
            return
        jump, missed = self.clock_rule.tick(now)
        self.tallies.missed_periods += missed
        if jump or self._jumped:
            if jump:
                self._restart(jump)
            self._jumped = False
            self._stop('clock jump', now)
            return
        odom_stamp, state = self.latest_odom
        self.publish_broadcast(odom_stamp, state)
        scan = self.latest_scan[1] if self.latest_scan is not None else None
        rear = self.latest_rear[1] if self.latest_rear is not None else None
        self.step_core(now, state, scan, rear=rear)

    def advance_lockstep(self) -> None:
        """Lock-step: run every step whose odometry, scan and broadcasts have arrived."""
        while True:
            opened = self.gate.open_next(self._steady_ns())
            if opened is not None:
                self.publish_broadcast(opened, self.gate.samples[opened])
            stamp = self.gate.pending
            if stamp is None or not self.gate.complete(stamp):
                return
            self._lockstep_step(stamp)

    def _lockstep_step(self, stamp: int) -> None:
        state, readings = self.gate.take(stamp)
        hold = self.fault or self.fleet_hold()
        if hold:                        # the step's command is a zero one
            self._stop(hold, stamp)
            self.publish_status(stamp, None)
            return
        scan, rear = readings.get('scan'), readings.get('rear scan')
        if scan is None and self.latest_scan is not None:
            scan = self.latest_scan[1]
        if rear is None and self.latest_rear is not None:
            rear = self.latest_rear[1]
        self.step_core(stamp, state, scan, up_to=stamp, rear=rear)

    # ------------------------------------------------------------------ safety
    def _stop(self, why: str, stamp: int) -> None:
        if why != self.hold:
            ages = self.freshness.ages(self._steady_ns())
            self.get_logger().warn('holding, cmd_vel zero: %s%s' % (
                why, ' (%s)' % ages if ages else ''))
            self.tallies.watchdog_stops += 1
        self.hold = why
        self.publish_cmd(0.0, 0.0, stamp)
        self._check_topic_types()

    def _on_watchdog(self) -> None:
        if self.lockstep:
            gate = self.gate
            if gate.pending is not None:
                if gate.timed_out(self._steady_ns(), self._values['lockstep_timeout']):
                    waited = (self._steady_ns() - gate.pending_since) * 1e-9
                    self.tallies.lockstep_timeouts += 1
                    self.get_logger().warn(
                        'lock-step: no %s for t = %.3f s after %.1f s; stepping without'
                        % (gate.missing(gate.pending), ns_to_seconds(gate.pending), waited))
                    self._lockstep_step(gate.pending)
                    self.advance_lockstep()
            else:
                seen = self.freshness.last['odometry']
                if seen is None or self._steady_ns() - seen > 10e9:
                    self._check_topic_types()
            return
        self.release_link()
        hold = self.fault or self.freshness.hold_reason(self._steady_ns())
        if hold:
            self._stop(hold, self.get_clock().now().nanoseconds)

    def _check_topic_types(self) -> None:
        """Warn when a topic of ours has endpoints of another message type."""
        now = self._steady_ns() * 1e-9
        if now - self._last_type_check < TYPE_CHECK_PERIOD:
            return
        self._last_type_check = now
        checks = [(self.odom_sub.topic_name, _TOPIC_TYPES['odom'],
                   self.get_publishers_info_by_topic, 'publishes'),
                  (self.cmd_pub.topic_name, 'geometry_msgs/msg/TwistStamped'
                   if self.cmd_vel_stamped else 'geometry_msgs/msg/Twist',
                   self.get_subscriptions_info_by_topic, 'subscribes')]
        if self.scan_sub is not None:
            checks.append((self.scan_sub.topic_name, _TOPIC_TYPES['scan'],
                           self.get_publishers_info_by_topic, 'publishes'))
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
        if self.odom_sub.get_publisher_count() < 1:
            return False
        if self.scan_sub is not None and self.scan_sub.get_publisher_count() < 1:
            return False
        if self.pose_sub is not None and self.pose_sub.get_publisher_count() < 1:
            return False
        if self.rear_sub is not None and self.rear_sub.get_publisher_count() < 1:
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
        return agent_status_values(
            self.agent, cmd, stamp, self.scale.to_si, self.tallies, self.peer_rejected_text(),
            self.link.dropped if self.link is not None else 0, list(self.trust.untrusted),
            self.lockstep, cmd is None and self.links_ready(), self.hold,
            self.skew.offsets(), self.deadline_missed, self.fleet.state(self._now_s()),
            speed_scale(self._values), self._nearest())

    def _nearest(self) -> str:
        """Return the scan's nearest reading as the core sees it ('' without a scan)."""
        if self.latest_scan is None:
            return ''
        ranges, angles = self.latest_scan[1]
        p = self.agent.params
        return nearest_text(ranges, angles, self.scale.to_si, p.range_min, p.range_max)

    def publish_status(self, stamp: int, cmd: Optional[Command]) -> None:
        """Publish the status: mode name, step, t, r, heard ids and tallies."""
        mode = cmd.mode.name if cmd is not None else self.agent.mode.name
        hold = self.hold
        if hold and hold == self.fleet_hold() and self.fleet.state(self._now_s()) == WAITING:
            hold = ''                   # where every robot begins: not a warning
        fault = self.fault or ('bumper hit (%s)' % self.fleet.bumper_text
                               if self.fleet.bumped_at is not None else '')
        level = agent_status_level(hold, list(self.trust.untrusted), cmd,
                                   self.agent.step_count, fault, self.skewed(),
                                   self.tallies.lockstep_timeouts)
        self.status_pub.publish(update_status(self._status_msg, mode,
                                              self.status_values(stamp, cmd), _LEVELS[level]))
        if level != self._diagnostic_level:
            self._diagnostic_level = level
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        """
        Publish the status on ``/diagnostics`` as a DiagnosticArray, the way ROS tools read it.

        Once a second (with the peer checks) and whenever the level changes;
        rqt_robot_monitor, Foxglove's diagnostics panel and diagnostic
        aggregators show it.
        """
        if not self._status_msg.message and self.agent.step_count == 0:
            self._status_msg.message = self.agent.mode.name
        self._diagnostics_msg.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(self._diagnostics_msg)

    def publish_stop(self) -> None:
        """Publish a zero cmd_vel (on the way out)."""
        self.hold = 'stopped'
        stamp = self.gate.last_step if self.gate.last_step is not None else 0
        if not self.lockstep:
            stamp = self.get_clock().now().nanoseconds
        self.publish_cmd(0.0, 0.0, stamp)

    def stop_robot(self, timeout_sec: float = 0.5) -> bool:
        """Publish a zero cmd_vel and wait (bounded) until it has been acknowledged."""
        return stop_robots([self], timeout_sec)


# --------------------------------------------------------------------------- mains

def stop_robots(nodes, timeout_sec: float = 0.5) -> bool:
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


def stop_agents(nodes, request) -> None:
    """Stop every agent's robot on the way out, and say why."""
    if not stop_robots(nodes):
        nodes[0].get_logger().debug('a zero cmd_vel was not acknowledged in time')
    if request.requested:
        nodes[0].get_logger().info('%s: zero cmd_vel sent, shutting down'
                                   % request.signal_name)


def main(args=None) -> int:
    """Run one agent node (``ros2 run consensus_agent agent``); return the exit status."""
    compiled.set_auto(False)    # a robot's agent: numpy unless CONSENSUS_KERNELS=numba

    def make_nodes(context, probe):
        namespace, probed = probe(NODE_NAME, {'id': 0})
        kwargs = {}
        if namespace == '/' and isinstance(probed['id'], int) and probed['id'] >= 1:
            kwargs['namespace'] = robot_namespace(probed['id'])
        return [AgentNode(**kwargs)]

    return run_nodes_main('agent', args, make_nodes, stop=stop_agents)


__all__ = ['AgentNode', 'ConfigError', 'main', 'stop_agents', 'stop_robots']


if __name__ == '__main__':
    sys.exit(main())
