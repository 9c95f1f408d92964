"""
The simulator node: every robot's base and laser, and the clock.

``ros2 run consensus_agent sim --ros-args -p scenario:=case_c_5pct -p lockstep:=true``

A thin rclpy shell around :class:`consensus_sim.bases.Bases` and its
:class:`consensus_sim.world.World` (the batch simulator's plant and ray
caster): ``cmd_vel`` in, motion integrated, odometry and scans out.  It is the
``/clock`` source (agents run with ``use_sim_time``).

Topics, SI units: ``/clock``; per robot i ``/robot<i>/odom`` (pose in ``map``,
twist in ``robot<i>/base_link``), ``/robot<i>/scan`` (frame
``robot<i>/base_laser``, ``inf`` where nothing is in range, sensor-data QoS),
subscriptions ``/robot<i>/cmd_vel`` (Twist, or TwistStamped with
``cmd_vel_stamped``) and ``/robot<i>/consensus/status`` (the agents' modes,
neighbours heard and tallies, recorded for the outcome); ``/arena/markers``
(transient local: walls, obstacles dark grey, zones light grey translucent,
robots as cylinders, refreshed every ``markers_period`` wall seconds).

Free-running (default): a steady timer advances one step every
T / ``real_time_factor`` wall seconds, with the newest command of each robot;
a command older than ``cmd_vel_timeout`` (sim time, as diff_drive_controller)
is replaced by a stop.  With ``timeout_estop`` (default) a base stops, as on
an emergency stop, within the step in which its command expires, so that a
dead agent's robot is at rest at most ``cmd_vel_timeout`` plus one period
after its last command; without it, the base brakes within its deceleration
limit once the command is stale.

Lock-step (``lockstep:=true``): publish every robot's odometry and scan
stamped t_k, then /clock t_k; wait until a command *and* a status for t_k
have arrived from every robot (stale TwistStamped commands, stamped for
another step, are ignored); apply all commands with ``Bases.apply``; advance.
A robot still missing after ``lockstep_timeout`` wall seconds (warning) is
treated as in free-running mode.  Before the first step the node waits until
every agent reports ``ready`` and every odometry/scan/cmd_vel endpoint has
matched (at most ``start_timeout`` s), so that no message of step 1 is lost.

Aggregate mode (``aggregate:=true``, with :mod:`consensus_agent.ros.swarm_node`):
instead of the topics per robot, one ``/swarm/samples`` table per step (every
robot's pose, velocity and ranges) and the swarms' ``/swarm/cmd_vel`` tables
(commands, modes, neighbours heard, tallies), as described in
:mod:`consensus_agent.ros.swarm_topics`; readiness comes from ``/swarm/status``.
Lock-step then waits for a command row stamped t_k of every robot.

Every step is recorded (true states; modes and neighbours heard from the
statuses for that step) into a :class:`consensus_sim.recording.RunResult`,
judged with :func:`consensus_sim.outcome.evaluate_counts` (back-tracks and
cut-off steps from the agents' last statuses, collisions from
``Bases.contacts``).  The run stops at ``steps`` or earlier with the batch
simulator's rule (:func:`consensus_sim.batch.settled_step` held for
:func:`consensus_sim.batch.settle_steps` steps); then ``out_dir`` receives
``summary.json``, ``trajectory.csv`` and the figures, the outcome is printed
and the process exits with status 0 (2 on a bad parameter or scenario).  A
lock-step run also writes ``timing.json``: wall time, real-time factor and
the per-step latency from a sample's publication to the last robot's
``cmd_vel`` (median, p99).  On SIGINT/SIGTERM the run is cut short and what
was recorded is judged and written the same way.

Optional odometry noise: ``odom_noise_std`` (m, Gaussian on x and y, seeded
by ``seed``) on the published odometry only; the recording keeps the true
states.
"""

import functools
import json
import math
from pathlib import Path
import sys
import time
from typing import Dict, List, Optional, Tuple

from consensus_agent.bagfile import RECORDER_STATUS_TOPIC
from consensus_agent.behaviours import BEHAVIOURS, Mode, MODE_NAMES
from consensus_agent.model import UnicycleState
from consensus_agent.parameters import EXECUTORS
from consensus_agent.ros.executors import run_nodes_main
from consensus_agent.ros.markers import arena_markers
from consensus_agent.ros.messages import (
    laserscan_msg, odometry_msg, stamp_ns, status_msg, status_values, time_msg,
    update_odometry, update_scan, update_status, velocity_from_twist)
from consensus_agent.ros.node_base import ConfigError, ConfiguredNode
from consensus_agent.ros.swarm_topics import (
    COMMAND_COLUMNS, COMMANDS_TOPIC, pack_table, sample_columns, SAMPLES_TOPIC,
    SWARM_STATUS_TOPIC, table_msg, unpack_table)
from consensus_agent.ros.topics import (
    CLOCK_QOS, CLOCK_TOPIC, CMD_VEL_TOPIC, DIAGNOSTICS_TOPIC, FLEET_QOS, FLEET_START_TOPIC,
    LATCHED_QOS, MARKERS_TOPIC, ODOM_TOPIC,
    rear_laser_frame, REAR_SCAN_TOPIC, robot_topic, SCAN_TOPIC, SENSOR_QOS, STATE_QOS,
    STATUS_TOPIC)
from consensus_agent.status import compact_ids, parse_ids
from consensus_sim.base_models import parse_base_models
from consensus_sim.bases import Bases
from consensus_sim.batch import record_contacts, settle_steps, settled_step
from consensus_sim.outcome import evaluate_counts
from consensus_sim.parameters import SIM_PARAMETERS
from consensus_sim.recording import RunResult
from consensus_sim.ros.drivers import cycle_scenario, DriverRig, parse_true_starts
from consensus_sim.sim_status import sim_status
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray, Header
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'sim'
#: Steady-clock period of the start barrier and lock-step timeout checks, s.
CHECK_PERIOD = 0.05
_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}


class SimNode(ConfiguredNode):
    """All simulated bases of a scenario: cmd_vel in; clock, odometry, scans out."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the plant and the ROS endpoints."""
        super().__init__(NODE_NAME, **kwargs)

    PARAMETERS = SIM_PARAMETERS

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        sc = self.declare_scenario()
        self.behaviour = self.declare_spec('behaviour', sc.behaviour)
        if self.behaviour not in BEHAVIOURS:
            raise ConfigError("parameter 'behaviour': %r is not one of %s" % (
                self.behaviour, ', '.join(BEHAVIOURS)))
        self.lockstep = self.declare_spec('lockstep')
        self.real_time_factor = self.declare_spec('real_time_factor')
        self.steps = self.declare_spec('steps', sc.consensus.step_max)
        self.early_stop = self.declare_spec('early_stop')
        self.cmd_vel_timeout = self.declare_spec('cmd_vel_timeout')
        self.timeout_estop = self.declare_spec('timeout_estop')
        self.aggregate = self.declare_spec('aggregate')
        if self.aggregate and sc.laser.rear:
            raise ConfigError("parameter 'aggregate': the swarm tables carry one scan per "
                              'robot, and scenario %s has laser.rear (a rear scanner)'
                              % sc.name)
        self.cmd_vel_stamped = self.declare_spec('cmd_vel_stamped')
        self.odom_noise_std = self.declare_spec('odom_noise_std')
        self.seed = self.declare_spec('seed', int(sc.seed))
        self.out_dir = self.declare_spec('out_dir', 'out/ros_%s_%s' % (sc.name, self.behaviour))
        self.write_figures = self.declare_spec('write_figures')
        self.lockstep_timeout = self.declare_spec('lockstep_timeout')
        self.wait_for_agents = self.declare_spec('wait_for_agents')
        self.wait_for_fleet_start = self.declare_spec('wait_for_fleet_start')
        if self.wait_for_fleet_start and self.lockstep:
            raise ConfigError('parameter wait_for_fleet_start: a lock-step run starts when '
                              'the agents are ready; the fleet start is for free-running runs')
        self.fleet_start_ns: Optional[int] = None
        self.start_timeout = self.declare_spec('start_timeout')
        self.start_delay = self.declare_spec('start_delay')
        self.markers_period = self.declare_spec('markers_period')
        self.executor_kind = self.declare_spec('executor')
        if self.executor_kind not in EXECUTORS:
            raise ConfigError("parameter 'executor': %r is not one of %s" % (
                self.executor_kind, ', '.join(EXECUTORS)))
        self.bag = self.declare_spec('bag')
        self.bag_recorder = None          # the recorder of ``bag`` (_make_bag_recorder)
        self.wait_for_recorder = self.declare_spec('wait_for_recorder')
        self._recorders: Dict[str, bool] = {}
        if self.wait_for_recorder:
            self._recorder_sub = self.create_subscription(
                DiagnosticStatus, RECORDER_STATUS_TOPIC, self._on_recorder_status,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.live_view = self._make_live_view()

        self.rig: Optional[DriverRig] = None
        kinds = self._base_models(sc)
        self.bases = self._make_bases(sc, kinds)
        self.world = self.bases.world
        self.n = sc.n
        self.ids = [r.id for r in sc.robots]
        self.period = sc.step_s
        self.period_ns = int(round(self.period * 1e9))
        laser = sc.laser
        self._angle_min = float(self.world.angles[0])
        self._angle_increment = laser.fov / (laser.beams - 1)
        self._rng = np.random.default_rng(self.seed)
        self._settle = settle_steps(sc)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        # Recording.
        self.states: List[np.ndarray] = [self.bases.as_array()]
        self.modes: List[np.ndarray] = [np.full(self.n, int(Mode.STARTUP), dtype=np.int8)]
        self.heard: List[np.ndarray] = [np.zeros(self.n, dtype=np.int16)]
        self.k = 0                      # steps done; the sample out is t_k = k T
        self._quiet = 0
        self.phase = 'waiting'          # waiting, running, done
        self.result: Optional[RunResult] = None
        self.stop_reason = ''
        # What the robots sent.
        self._cmds: Dict[int, Tuple[float, float]] = {}
        self._last_cmd: Dict[int, Tuple[float, float, int]] = {}  # v, omega, sim ns
        self._step_status: Dict[int, Dict[str, str]] = {}
        self._latest_status: Dict[int, Dict[str, str]] = {}
        self._ready: Dict[int, bool] = {}
        self._awaiting = False
        self._since = 0
        self._ready_since: Optional[int] = None
        self._created = self._steady_ns()
        self._started_ns: Optional[int] = None
        self._finished_ns: Optional[int] = None
        self._last_markers = -math.inf
        self.rejected = 0
        self.stale_commands = 0
        self.lockstep_timeouts = 0
        # Lock-step timing per step, from the start of the sample's publication:
        self.step_wall_ns: List[int] = []   # ... to the last command and status
        self.cmd_wall_ns: List[int] = []    # ... to the last command
        self._cmds_done_ns: Optional[int] = None

        blank = UnicycleState(0.0, 0.0, 0.0)
        self._odom_msgs = [odometry_msg(blank, 0, self.scale, rid) for rid in self.ids]
        self._scan_msgs = [laserscan_msg(
            np.zeros(laser.beams), self._angle_min, self._angle_increment, laser.range_min,
            laser.range_max, 0, self.scale, rid, scan_time=self.period) for rid in self.ids]
        self._rear_msgs = [laserscan_msg(
            np.zeros(laser.beams), self._angle_min, self._angle_increment, laser.range_min,
            laser.range_max, 0, self.scale, rid, scan_time=self.period,
            frame_id=rear_laser_frame(rid)) for rid in self.ids] if sc.laser.rear else []
        self.clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, CLOCK_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED_QOS)
        self.odom_pubs, self.scan_pubs, self.cmd_subs, self.status_subs = [], [], [], []
        if self.aggregate:
            self._index = {rid: i for i, rid in enumerate(self.ids)}
            self._samples_msg = table_msg(sample_columns(laser.beams))
            self._sample_rows = np.empty((self.n, len(sample_columns(laser.beams))))
            self._sample_rows[:, 0] = self.ids
            self.samples_pub = self.create_publisher(Float64MultiArray, SAMPLES_TOPIC,
                                                     STATE_QOS)
            self.swarm_cmd_sub = self.create_subscription(
                Float64MultiArray, COMMANDS_TOPIC, self.on_swarm_commands, STATE_QOS)
            self.swarm_status_sub = self.create_subscription(
                DiagnosticStatus, SWARM_STATUS_TOPIC, self.on_swarm_status, STATE_QOS)
        elif any(kind != 'ideal' for kind in kinds):
            self._make_status_subs()
            self.rig = DriverRig(self, kinds)
        else:
            self._make_robot_endpoints()
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                     STATE_QOS)
        self._diagnostics = DiagnosticArray(status=[status_msg(
            self.get_fully_qualified_name(), 'simulator', '', {})])
        self._diagnostic_level = None
        self._started_without = ''
        self._diagnostics_timer = self.create_timer(1.0, self.publish_diagnostics,
                                                    clock=self._steady)
        self.fleet_sub = None
        if self.wait_for_fleet_start:
            self.fleet_sub = self.create_subscription(Header, FLEET_START_TOPIC,
                                                      self._on_fleet_start, FLEET_QOS)
        self._check_timer = self.create_timer(CHECK_PERIOD, self._on_check, clock=self._steady)
        self._step_timer = None
        if not self.lockstep:
            tick = self.rig.dt if self.rig is not None else self.period
            self._step_timer = self.create_timer(tick / self.real_time_factor,
                                                 self._on_free_tick, clock=self._steady)
        self.bag_recorder = self._make_bag_recorder()
        self.publish_clock()
        self.publish_markers(force=True)
        self.get_logger().info(
            'sim: scenario %s, %d robots, %s, T = %g s, at most %d steps, cmd_vel %s%s' % (
                sc.name, self.n, 'lock-step' if self.lockstep else
                'free-running at %gx real time' % self.real_time_factor, self.period,
                self.steps, 'TwistStamped' if self.cmd_vel_stamped else 'Twist',
                ', waiting for the agents' if self.wait_for_agents else ''))
        if not self.wait_for_agents:
            self.start()

    def _base_models(self, sc) -> Tuple[str, ...]:
        """Declare ``base_models`` and ``true_starts``; return one base model per robot."""
        text = self.declare_spec('base_models', ','.join(r.base for r in sc.robots))
        try:
            kinds = parse_base_models(text, sc.n)
        except ValueError as exc:
            raise ConfigError("parameter 'base_models': %s" % exc) from None
        try:
            self.true_starts = parse_true_starts(self.declare_spec('true_starts'),
                                                 [r.id for r in sc.robots])
        except ValueError as exc:
            raise ConfigError("parameter 'true_starts': %s" % exc) from None
        models = sorted({kind for kind in kinds if kind != 'ideal'})
        if models:
            what = 'base models %s run free-running on the wall clock' % ', '.join(models)
            if self.lockstep:
                raise ConfigError("parameter 'lockstep': %s (lockstep:=false)" % what)
            if self.aggregate:
                raise ConfigError("parameter 'aggregate': %s, with topics per robot" % what)
            if self.real_time_factor != 1.0:
                raise ConfigError("parameter 'real_time_factor': %s (1), got %g"
                                  % (what, self.real_time_factor))
            if self.bag:
                raise ConfigError("parameter 'bag': not with %s (use the record node)" % what)
        return kinds

    def _make_bases(self, sc, kinds) -> Bases:
        """Return the bases (stepped every cycle with base models), at the true starts."""
        driven = any(kind != 'ideal' for kind in kinds)
        bases = Bases(cycle_scenario(sc) if driven else sc)
        if not self.true_starts:
            return bases
        mpu = self.scale.metres_per_unit
        for i, robot in enumerate(sc.robots):
            if robot.id in self.true_starts:
                x, y, yaw = self.true_starts[robot.id]
                bases.states[i] = UnicycleState(x / mpu, y / mpu, yaw)
        if bases.world.blocked(bases.positions()).any() or bases.world.robot_contacts(
                bases.positions()):
            raise ConfigError("parameter 'true_starts': a robot would start in a wall, an "
                              'obstacle or another robot')
        return bases

    def _make_live_view(self):
        """Start the live view's server when ``live`` is set (the extra live)."""
        live = self.declare_spec('live')
        host, port = self.declare_spec('live_host'), self.declare_spec('live_port')
        if not live:
            return None
        from consensus_agent.bagfile import MissingExtra
        from consensus_sim.live import LiveView
        try:
            view = LiveView(self.scenario, host=host, port=port)
        except (MissingExtra, OSError, RuntimeError) as exc:
            raise ConfigError("parameter 'live': %s" % exc) from None
        self.get_logger().info('sim: live view on %s%s' % (view.url, view.exposure_note()))
        return view

    def _make_bag_recorder(self):
        """Return the recorder of ``bag`` (a node of this process), or None."""
        if not self.bag:
            return None
        if self.aggregate:
            raise ConfigError("parameter 'bag': records the topics per robot, not the swarm "
                              'tables of aggregate:=true')
        from consensus_agent.bagfile import group_topics
        from consensus_agent.ros.recorder import RecorderNode
        from rclpy.parameter import Parameter
        # What this node publishes and receives is handed over; the agents'
        # broadcasts, which it does not take, are subscribed to.
        pushed = [t.name for t in group_topics(self.ids) if t.key != 'consensus/pose']
        return RecorderNode(pushed=pushed, context=self.context, parameter_overrides=[
            Parameter('scenario', value=self.scenario.source),
            Parameter('ids', value=list(self.ids)), Parameter('bag', value=self.bag),
            Parameter('lockstep', value=self.lockstep)])

    def _on_recorder_status(self, msg: DiagnosticStatus) -> None:
        """
        Note whether a recorder has matched every topic (``wait_for_recorder``).

        This node's own recorder (``bag``) is not one of them: it matches at
        once in this process, and counting it would let the run start before
        the recorders of other processes had been heard of at all.
        """
        if self.bag_recorder is not None and any(
                kv.key == 'bag' and kv.value == str(self.bag_recorder.bag.path)
                for kv in msg.values):
            return
        self._recorders[msg.name] = msg.message == 'matched'

    def _to_bag(self, topic: str, msg) -> None:
        if self.bag_recorder is not None:
            self.bag_recorder.push(topic, msg)

    def recording_missing(self) -> List[str]:
        """Return what the run's recorders still wait for before the first step."""
        missing = []
        if self.bag_recorder is not None and self.bag_recorder.unmatched():
            missing.append('bag: %d topic(s) not matched yet'
                           % len(self.bag_recorder.unmatched()))
        if self.wait_for_recorder:
            waiting = sorted(name for name, matched in self._recorders.items() if not matched)
            if not self._recorders:
                missing.append('no recorder on %s' % RECORDER_STATUS_TOPIC)
            elif waiting:
                missing.append('recorder %s not matched yet' % ', '.join(waiting))
        return missing

    def _show_live(self, statuses: Dict[int, Dict[str, str]], modes) -> None:
        """Show the sample t_k with each robot's mode and the ids it heard."""
        heard = []
        for i in range(self.n):
            try:
                heard.append(parse_ids(statuses.get(i, {}).get('heard', '')))
            except ValueError:
                heard.append(())
        self.live_view.show(self.t_ns, self.states[-1], modes, heard)

    def _make_status_subs(self) -> None:
        self.status_subs = [self.create_subscription(
            DiagnosticStatus, robot_topic(rid, STATUS_TOPIC),
            functools.partial(self.on_status, i), STATE_QOS) for i, rid in enumerate(self.ids)]

    def _make_robot_endpoints(self) -> None:
        self.odom_pubs = [self.create_publisher(Odometry, robot_topic(i, ODOM_TOPIC), STATE_QOS)
                          for i in self.ids]
        self.scan_pubs = [self.create_publisher(LaserScan, robot_topic(i, SCAN_TOPIC),
                                                SENSOR_QOS) for i in self.ids]
        # A rear scanner (laser.rear): the same scanner looking backward.
        self.rear_pubs = [self.create_publisher(LaserScan, robot_topic(i, REAR_SCAN_TOPIC),
                                                SENSOR_QOS) for i in self.ids] \
            if self.scenario.laser.rear else []
        kind = TwistStamped if self.cmd_vel_stamped else Twist
        self.cmd_subs = [self.create_subscription(
            kind, robot_topic(rid, CMD_VEL_TOPIC), functools.partial(self.on_cmd_vel, i),
            STATE_QOS) for i, rid in enumerate(self.ids)]
        self.status_subs = [self.create_subscription(
            DiagnosticStatus, robot_topic(rid, STATUS_TOPIC),
            functools.partial(self.on_status, i), STATE_QOS) for i, rid in enumerate(self.ids)]

    # ------------------------------------------------------------------ helpers
    def _steady_ns(self) -> int:
        return self._steady.now().nanoseconds

    @property
    def t_ns(self) -> int:
        """Return the sim time of the sample out (t_k = k T), ns."""
        return self.k * self.period_ns

    @property
    def done(self) -> bool:
        """Return True when the run is over."""
        return self.phase == 'done'

    # ------------------------------------------------------------------ inputs
    def on_cmd_vel(self, index: int, msg) -> None:
        """Take robot ``index``'s (0-based) command; in lock-step it answers t_k."""
        self._to_bag(self.cmd_subs[index].topic_name, msg)
        twist = msg.twist if self.cmd_vel_stamped else msg
        velocity = velocity_from_twist(twist, self.scale)
        if velocity is None:
            self.rejected += 1
            self.get_logger().warn('robot %d: rejected a cmd_vel with non-finite values'
                                   % self.ids[index], throttle_duration_sec=5.0)
            return
        if self.lockstep and self.cmd_vel_stamped and self.phase == 'running' and \
                stamp_ns(msg.header.stamp) != self.t_ns:
            self.stale_commands += 1
            return
        self._last_cmd[index] = (velocity[0], velocity[1], self.t_ns)
        if self.lockstep and self._awaiting:
            self._cmds[index] = velocity
            if len(self._cmds) == self.n and self._cmds_done_ns is None:
                self._cmds_done_ns = self._steady_ns()
            self._maybe_advance()

    def on_status(self, index: int, msg: DiagnosticStatus) -> None:
        """Record robot ``index``'s status (mode, heard, tallies; ready before step 1)."""
        self._to_bag(self.status_subs[index].topic_name, msg)
        values = status_values(msg)
        values['mode'] = msg.message
        try:
            step = int(values.get('step', '-1'))
            stamp = int(values.get('stamp_ns', '-1'))
        except ValueError:
            self.rejected += 1
            return
        if step == 0:
            self._ready[index] = values.get('ready') == 'true'
            return
        self._latest_status[index] = values
        if self.lockstep and self._awaiting and stamp == self.t_ns:
            self._step_status[index] = values
            self._maybe_advance()

    def on_swarm_commands(self, msg: Float64MultiArray) -> None:
        """Take a swarm's command table; in lock-step it answers t_k for its robots."""
        try:
            stamp, rows = unpack_table(msg, len(COMMAND_COLUMNS))
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warn('rejected a command table: %s' % exc,
                                   throttle_duration_sec=5.0)
            return
        if self.lockstep and self.phase == 'running' and stamp != self.t_ns:
            self.stale_commands += len(rows)
            return
        scale = self.scale.metres_per_unit
        answered = self.lockstep and self._awaiting
        for row in rows.tolist():
            rid, v, omega, mode, heard, backtracks, cut = row
            index = self._index.get(int(rid)) if math.isfinite(rid) else None
            if index is None or not all(math.isfinite(value) for value in row):
                self.rejected += 1
                self.get_logger().warn('rejected a command row for robot %r' % rid,
                                       throttle_duration_sec=5.0)
                continue
            velocity = (v / scale, omega)
            self._last_cmd[index] = (velocity[0], velocity[1], self.t_ns)
            values = {'mode': MODE_NAMES[int(mode)] if 0 <= mode < len(MODE_NAMES) else '',
                      'heard_count': int(heard), 'backtracks': int(backtracks),
                      'disconnected_steps': int(cut)}
            self._latest_status[index] = values
            if answered:
                self._cmds[index] = velocity
                self._step_status[index] = values
        if answered:
            if len(self._cmds) == self.n and self._cmds_done_ns is None:
                self._cmds_done_ns = self._steady_ns()
            self._maybe_advance()

    def on_swarm_status(self, msg: DiagnosticStatus) -> None:
        """Note which robots a swarm node hosts and whether it is ready."""
        values = status_values(msg)
        if values.get('step') != '0':
            return
        try:
            ids = parse_ids(values.get('ids', ''))
        except ValueError:
            self.rejected += 1
            return
        for rid in ids:
            if rid in self._index:
                self._ready[self._index[rid]] = values.get('ready') == 'true'

    # ------------------------------------------------------------------ outputs
    def clock_msg(self, t_ns: int) -> ClockMsg:
        """Return a /clock message at ``t_ns``, recorded in the bag."""
        msg = ClockMsg(clock=time_msg(t_ns))
        self._to_bag(CLOCK_TOPIC, msg)
        return msg

    def publish_clock(self) -> None:
        """Publish /clock at t_k."""
        msg = ClockMsg(clock=time_msg(self.t_ns))
        self.clock_pub.publish(msg)
        self._to_bag(CLOCK_TOPIC, msg)

    def publish_sample(self) -> None:
        """Publish every robot's odometry and scan, then /clock, all stamped t_k."""
        t_ns = self.t_ns
        self._since = self._steady_ns()
        self._cmds_done_ns = None
        noise = self.odom_noise_std / self.scale.metres_per_unit
        if self.aggregate:
            self._publish_table(t_ns, noise)
        else:
            self._publish_per_robot(t_ns, noise)
        # The clock last: lock-step agents step on the samples, not on the
        # clock, and free-running ones tick on it with the samples in hand.
        self.publish_clock()
        self._cmds.clear()
        self._step_status.clear()
        self._awaiting = True
        self.publish_markers()

    def _publish_per_robot(self, t_ns: int, noise: float) -> None:
        # Odometry first: each agent's broadcast, which its neighbours wait
        # for, goes out when its odometry arrives.
        for i in range(self.n):
            s = self.bases.states[i]
            if noise > 0.0:
                dx, dy = self._rng.normal(0.0, noise, 2)
                s = UnicycleState(s.x + dx, s.y + dy, s.phi, s.v, s.omega)
            msg = update_odometry(self._odom_msgs[i], s, t_ns, self.scale)
            self.odom_pubs[i].publish(msg)
            self._to_bag(self.odom_pubs[i].topic_name, msg)
        ranges = self.bases.scan()
        for i in range(self.n):
            msg = update_scan(self._scan_msgs[i], ranges[i], t_ns, self.scale)
            self.scan_pubs[i].publish(msg)
            self._to_bag(self.scan_pubs[i].topic_name, msg)
        if self.rear_pubs:
            rear = self.bases.scan(rear=True)
            for i in range(self.n):
                self.rear_pubs[i].publish(update_scan(self._rear_msgs[i], rear[i], t_ns,
                                                      self.scale))

    def _publish_table(self, t_ns: int, noise: float) -> None:
        rows, mpu = self._sample_rows, self.scale.metres_per_unit
        rows[:, 1:6] = self.states[-1]         # the recorded states after the last step
        if noise > 0.0:
            rows[:, 1:3] += self._rng.normal(0.0, noise, (self.n, 2))
        rows[:, 6:] = self.bases.scan()
        rows[:, [1, 2, 4]] *= mpu
        rows[:, 6:] *= mpu
        self.samples_pub.publish(pack_table(self._samples_msg, t_ns, rows))

    def publish_markers(self, force: bool = False) -> None:
        """Publish the arena markers, at most every ``markers_period`` wall s."""
        now = self._steady_ns() * 1e-9
        if not force and (self.markers_period <= 0.0
                          or now - self._last_markers < self.markers_period):
            return
        self._last_markers = now
        msg = arena_markers(self.scenario, self.scale, self.bases.poses(), self.t_ns)
        self.markers_pub.publish(msg)
        self._to_bag(MARKERS_TOPIC, msg)

    # ------------------------------------------------------------------ the loop
    def _on_fleet_start(self, msg: Header) -> None:
        if self.phase == 'waiting':
            self.fleet_start_ns = stamp_ns(msg.stamp)
            self.get_logger().info('sim: the fleet starts at %.3f s' % (
                self.fleet_start_ns * 1e-9))

    def missing_endpoints(self) -> List[str]:
        """Return what is not ready yet for the first step ([] when all is)."""
        missing = self.recording_missing()
        if self.wait_for_fleet_start:
            if self.fleet_start_ns is None:
                missing.append('the fleet start (%s)' % FLEET_START_TOPIC)
            elif self.get_clock().now().nanoseconds < self.fleet_start_ns:
                missing.append('the fleet start at %.3f s' % (self.fleet_start_ns * 1e-9))
        if self.aggregate:
            absent = [rid for i, rid in enumerate(self.ids) if not self._ready.get(i, False)]
            if self.wait_for_agents and absent:
                missing.append('no swarm ready for robots %s' % compact_ids(absent))
            if self.samples_pub.get_subscription_count() < 1:
                missing.append('/swarm/samples unheard')
            if self.swarm_cmd_sub.get_publisher_count() < 1:
                missing.append('no /swarm/cmd_vel')
            return missing
        if self.rig is not None:
            return missing + self.rig.missing()
        for i, rid in enumerate(self.ids):
            gaps = []
            if self.wait_for_agents and not self._ready.get(i, False):
                gaps.append('agent not ready')
            if self.odom_pubs[i].get_subscription_count() < 1:
                gaps.append('odom unheard')
            if self.scan_pubs[i].get_subscription_count() < 1:
                gaps.append('scan unheard')
            if self.rear_pubs and self.rear_pubs[i].get_subscription_count() < 1:
                gaps.append('rear scan unheard')
            if self.cmd_subs[i].get_publisher_count() < 1:
                gaps.append('no cmd_vel')
            if self.status_subs[i].get_publisher_count() < 1:
                gaps.append('no status')
            if gaps:
                missing.append('robot%d: %s' % (rid, ', '.join(gaps)))
        return missing

    def start(self) -> None:
        """Start the run: publish the first sample (t = 0)."""
        if self.phase != 'waiting':
            return
        self.phase = 'running'
        self._started_ns = self._steady_ns()
        mode = 'lock-step' if self.lockstep else 'free-running'
        self.get_logger().info('sim: running (%s)' % mode)
        if self.rig is not None:
            self.rig.start()
            return
        self.publish_sample()

    def _on_check(self) -> None:
        self.publish_diagnostics(only_on_change=True)
        now = self._steady_ns()
        if self.phase == 'waiting':
            missing = self.missing_endpoints()
            if not missing:
                if self._ready_since is None:
                    self._ready_since = now
                if self.fleet_start_ns is not None or \
                        (now - self._ready_since) * 1e-9 >= self.start_delay:
                    self.start()        # at the fleet's start, at once
                return
            self._ready_since = None
            if (now - self._created) * 1e-9 > self.start_timeout:
                self.get_logger().warn('sim: starting without %s after %.0f s' % (
                    '; '.join(missing), self.start_timeout))
                self._started_without = '; '.join(missing)
                self.start()
            else:
                self.get_logger().info('sim: waiting for %s' % '; '.join(missing),
                                       throttle_duration_sec=5.0)
            return
        if self.phase == 'running' and self.lockstep and self._awaiting:
            waited = (now - self._since) * 1e-9
            if waited > self.lockstep_timeout:
                self.lockstep_timeouts += 1
                absent = [rid for i, rid in enumerate(self.ids)
                          if i not in self._cmds or i not in self._step_status]
                self.get_logger().warn('sim: step %d (t = %.3f s): nothing from robots %s '
                                       'after %.1f s; going on without' % (
                                           self.k + 1, self.t_ns * 1e-9, absent, waited))
                self.advance()

    def publish_diagnostics(self, only_on_change: bool = False) -> None:
        """
        Publish the simulator's status on ``/diagnostics`` (a DiagnosticArray).

        Once a second, and at every check when the level changed
        (:func:`consensus_sim.sim_status.sim_status` sets it).
        """
        missing = self.missing_endpoints() if self.phase == 'waiting' else []
        level, message, values = sim_status(
            self.phase, self.k, self.t_ns * 1e-9, self.n, missing,
            (self._steady_ns() - self._created) * 1e-9, self.start_timeout,
            self.lockstep_timeouts, self.rejected, self.stale_commands, self.stop_reason,
            self._started_without)
        if only_on_change and level == self._diagnostic_level:
            return
        self._diagnostic_level = level
        update_status(self._diagnostics.status[0], message, values, _LEVELS[level])
        self._diagnostics.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(self._diagnostics)

    def _maybe_advance(self) -> None:
        if len(self._cmds) == self.n and len(self._step_status) == self.n:
            self.advance()

    def _on_free_tick(self) -> None:
        if self.phase == 'running':
            if self.rig is not None:
                self.rig.catch_up()
            else:
                self.advance()

    def command_for(self, index: int) -> Tuple[float, float]:
        """Return the command robot ``index`` gets for this step (stop when stale)."""
        if index in self._cmds:
            return self._cmds[index]
        if self.stale_after(index, 0.0):
            return 0.0, 0.0
        last = self._last_cmd[index]
        return last[0], last[1]

    def stale_after(self, index: int, seconds: float) -> bool:
        """Return True when robot ``index``'s command is older than the timeout ``seconds`` on."""
        if index in self._cmds:
            return False
        last = self._last_cmd.get(index)
        return last is None or ((self.t_ns - last[2]) * 1e-9 + seconds
                                > self.cmd_vel_timeout + 1e-9)

    def advance(self) -> None:
        """Apply this step's commands, record the step and publish the next sample."""
        if self.phase != 'running':
            return
        if self.rig is not None:
            self.rig.cycle()            # base models: one cycle (a step takes several)
            return
        if self.lockstep:
            now = self._steady_ns()
            self.step_wall_ns.append(now - self._since)
            self.cmd_wall_ns.append((self._cmds_done_ns or now) - self._since)
        self._awaiting = False
        commands = [self.command_for(i) for i in range(self.n)]
        statuses = self._step_status if self.lockstep else self._latest_status
        modes, heard = self.modes_heard(statuses)
        if self.live_view is not None:
            self._show_live(statuses, modes)
        # The e-stop: a command that expires within this step stops its base.
        halt = ([i for i in range(self.n) if self.stale_after(i, self.period)]
                if self.timeout_estop else ())
        self.bases.apply(commands, halt, modes)
        self.k += 1
        self.states.append(self.bases.as_array())
        self.modes.append(modes)
        self.heard.append(heard)
        settled = settled_step(self.states[-1], modes, self.modes[-2])
        self._quiet = self._quiet + 1 if settled else 0
        if self.early_stop and self._quiet >= self._settle:
            self.finish('settled')
        elif self.k >= self.steps:
            self.finish('step limit')
        else:
            self.publish_sample()

    def modes_heard(self, statuses: Dict[int, Dict[str, str]]) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return each robot's mode (its last one if it sent nothing) and neighbours heard.

        A heard list that does not parse (a peer's word) counts as none heard.
        """
        modes = self.modes[-1].copy()
        heard = np.zeros(self.n, dtype=np.int16)
        for i in range(self.n):
            values = statuses.get(i)
            if values is None:
                continue
            if values.get('mode') in MODE_NAMES:
                modes[i] = MODE_NAMES.index(values['mode'])
            try:
                heard[i] = values['heard_count'] if 'heard_count' in values else \
                    len(parse_ids(values.get('heard', '')))
            except ValueError:
                pass
        return modes, heard

    def record_step(self, modes: np.ndarray, heard: np.ndarray) -> None:
        """Record a step of a run with base models (the truth) and judge whether it is over."""
        if self.live_view is not None:
            self._show_live(self._latest_status, modes)
        self.k += 1
        self.states.append(self.bases.as_array())
        self.modes.append(modes)
        self.heard.append(heard)
        settled = settled_step(self.states[-1], modes, self.modes[-2])
        self._quiet = self._quiet + 1 if settled else 0
        if self.early_stop and self._quiet >= self._settle:
            self.finish('settled')
        elif self.k >= self.steps:
            self.finish('step limit')
        else:
            self.publish_markers()

    def finish(self, reason: str) -> RunResult:
        """End the run (or cut it short) and judge it; return the result."""
        if self.result is not None:
            return self.result
        self.phase = 'done'
        self._finished_ns = self._steady_ns()
        self._awaiting = False
        self.stop_reason = reason
        self.publish_diagnostics()
        self.publish_clock()
        self.publish_markers(force=True)
        if self.live_view is not None:
            self._show_live(self._latest_status, self.modes[-1])
        self.result = self.run_result()
        self.get_logger().info('sim: done after %d steps (%s)' % (self.k, reason))
        stats = self.timing()
        if stats:
            self.get_logger().info(
                'sim: %d steps in %.2f s wall: real-time factor %.1f; sample out -> last '
                'cmd_vel median %.2f ms, p99 %.2f ms' % (
                    self.k, stats['wall_s'], stats['real_time_factor'],
                    stats['cmd_latency_median_ms'], stats['cmd_latency_p99_ms']))
        return self.result

    def timing(self) -> Dict[str, float]:
        """
        Return lock-step timing: wall time, real-time factor and step latencies.

        Latencies run from the start of a sample's publication to the last
        robot's command (``cmd_latency_*``) and to the last command and status
        (``step_latency_*``), in ms.
        """
        if not self.step_wall_ns or self._started_ns is None:
            return {}
        end = self._finished_ns if self._finished_ns is not None else self._steady_ns()
        wall = (end - self._started_ns) * 1e-9
        cmd = np.array(self.cmd_wall_ns, dtype=float) * 1e-6
        step = np.array(self.step_wall_ns, dtype=float) * 1e-6
        return {'steps': self.k, 'wall_s': wall,
                'real_time_factor': self.k * self.period / wall if wall > 0 else math.inf,
                'cmd_latency_median_ms': float(np.median(cmd)),
                'cmd_latency_p99_ms': float(np.percentile(cmd, 99)),
                'step_latency_median_ms': float(np.median(step)),
                'step_latency_p99_ms': float(np.percentile(step, 99))}

    def run_result(self) -> RunResult:
        """Return the recording so far, judged like a batch run."""
        sc = self.scenario
        modes = np.array(self.modes, dtype=np.int8)
        modes[0] = int(Mode.STARTUP)
        result = RunResult(scenario=sc, behaviour=self.behaviour, seed=self.seed,
                           t=np.arange(self.k + 1) * self.period,
                           states=np.array(self.states), modes=modes, mode_names=MODE_NAMES,
                           heard=np.array(self.heard, dtype=np.int16), outcome=None)

        def tally(key):
            out = []
            for i in range(self.n):
                try:
                    out.append(int(self._latest_status.get(i, {}).get(key, 0)))
                except ValueError:
                    out.append(0)
            return out

        contacts = self.bases.contacts if self.rig is None else \
            self.rig.step_contacts(self.bases.contacts)
        result.outcome = evaluate_counts(result, tally('backtracks'),
                                         tally('disconnected_steps'), contacts)
        record_contacts(result, contacts)
        if self.rig is not None:
            result.extra['base_models'] = list(self.rig.kinds)
            result.extra['odometry_drift'] = self.rig.drift(result.states)
        result.extra['step_max'] = self.steps
        result.extra['ros'] = {'lockstep': self.lockstep, 'stop_reason': self.stop_reason,
                               'lockstep_timeouts': self.lockstep_timeouts,
                               'rejected': self.rejected, **self.timing()}
        return result

    def write_outputs(self) -> Dict[str, Path]:
        """Write summary.json, trajectory.csv and the figures to ``out_dir``."""
        from consensus_sim.report import write_summary_json, write_trajectory_csv

        result = self.result if self.result is not None else self.finish('interrupted')
        if not self.out_dir:
            return {}
        out = Path(self.out_dir)
        written = {}
        if self.write_figures:
            from consensus_sim.figures import write_run_figures
            written.update(write_run_figures(result, out))
        written['trajectory'] = write_trajectory_csv(result, out / 'trajectory.csv')
        written['summary'] = write_summary_json(result, out / 'summary.json')
        if self.rig is not None:
            # What the robots' odometry said, and how far it drifted from the truth.
            summary = json.loads(written['summary'].read_text())
            summary['scenario_file'] = str(Path(self.scenario.source).resolve())
            summary['base_models'] = result.extra['base_models']
            summary['odometry_drift'] = result.extra['odometry_drift']
            written['summary'].write_text(json.dumps(summary, indent=2) + '\n')
            written['odometry'] = out / 'odometry.csv'
            self.rig.write_odometry_csv(written['odometry'], result.t)
        stats = self.timing()
        if stats:
            written['timing'] = out / 'timing.json'
            written['timing'].write_text(json.dumps(stats, indent=2) + '\n')
        return written


def main(args=None) -> int:
    """Run the simulator node (``ros2 run consensus_agent sim``); return the exit status."""
    from consensus_sim.report import outcome_lines

    def finish(nodes, request):
        node = nodes[0]
        if not node.done:
            node.finish('interrupted (%s)' % (request.signal_name or 'shutdown'))
        written = node.write_outputs()
        print(outcome_lines(node.result), flush=True)
        print('  (%d steps, %s)' % (node.k, node.stop_reason), flush=True)
        for path in written.values():
            print('  wrote %s' % path, flush=True)

    def make_nodes(context, probe):
        sim = SimNode()
        # The bag: a recorder node in this process, on the same group and mode.
        return [sim] + ([sim.bag_recorder] if sim.bag_recorder is not None else [])

    def stop(nodes, request):
        for node in nodes[1:]:
            node.close()
        if nodes[0].live_view is not None:
            nodes[0].live_view.close()

    ended = []

    def done(nodes):
        # With a bag, the recorder takes the run's last messages first (at
        # most 2 s: free-running agents go on sending zero commands).
        if not nodes[0].done:
            return False
        if not ended:
            ended.append(time.monotonic())
        quiet = all(node.quiet_for(0.3) for node in nodes[1:])
        return quiet or time.monotonic() - ended[0] > 2.0

    return run_nodes_main('sim', args, make_nodes, stop=stop, finish=finish, done=done)


__all__ = ['ConfigError', 'SimNode', 'main']


if __name__ == '__main__':
    sys.exit(main())
