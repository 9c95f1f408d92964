"""
The simulator node in a private rclpy context, its methods called directly.

The node is never spun, so it never starts or steps by itself: each test
calls :meth:`SimNode.start` and :meth:`SimNode.advance` when it wants to.  A
listener node in the same context checks what goes out.
"""

import math

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip('rclpy')

from consensus_agent.behaviours import Mode  # noqa: E402, I100
from consensus_agent.ros.messages import quaternion_to_yaw, stamp_ns, status_msg  # noqa: E402
from consensus_agent.ros.node_base import ConfigError  # noqa: E402
from consensus_agent.ros.topics import SENSOR_QOS  # noqa: E402
from consensus_agent.scenario_loader import load_scenario  # noqa: E402
from consensus_sim.bases import Bases  # noqa: E402
from consensus_sim.ros.sim_node import SimNode  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
import numpy as np  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_listener import Listener  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

SCENARIO = 'case_c_5pct'
MPU = 0.001
DEEP = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def make_sim(context, **params):
    params.setdefault('scenario', SCENARIO)
    params.setdefault('out_dir', '')
    overrides = [Parameter(name, value=value) for name, value in params.items()]
    return SimNode(context=context, parameter_overrides=overrides)


@pytest.fixture
def sim(ros_context):
    node = make_sim(ros_context, lockstep=True)
    yield node
    node.destroy_node()


def test_sample_is_published_in_si_units_with_laser_geometry(ros_context, sim):
    scenario = load_scenario(SCENARIO)
    listener = Listener(ros_context, [('/robot1/odom', Odometry, DEEP),
                                      ('/robot1/scan', LaserScan, SENSOR_QOS),
                                      ('/clock', Clock, DEEP)])
    try:
        listener.wait_matched(sim.odom_pubs[0], sim.scan_pubs[0], sim.clock_pub)
        sim.start()
        assert listener.spin_until(lambda: all(listener.messages.values()))
    finally:
        listener.close()
    odom = listener.messages['/robot1/odom'][-1]
    start = scenario.robots[0]
    assert odom.header.frame_id == 'map' and odom.child_frame_id == 'robot1/base_link'
    assert stamp_ns(odom.header.stamp) == 0
    assert odom.pose.pose.position.x == pytest.approx(start.x * MPU, abs=1e-15)
    assert odom.pose.pose.position.y == pytest.approx(start.y * MPU, abs=1e-15)
    assert quaternion_to_yaw(odom.pose.pose.orientation) == pytest.approx(start.heading)
    assert odom.twist.twist.linear.x == 0.0
    scan = listener.messages['/robot1/scan'][-1]
    laser = scenario.laser
    assert scan.header.frame_id == 'robot1/base_laser'
    assert len(scan.ranges) == laser.beams
    assert scan.angle_min == pytest.approx(-laser.fov / 2.0, abs=1e-6)
    assert scan.angle_max == pytest.approx(laser.fov / 2.0, abs=1e-6)
    assert scan.angle_increment == pytest.approx(laser.fov / (laser.beams - 1), abs=1e-7)
    assert scan.range_max == pytest.approx(laser.range_max * MPU)
    assert scan.range_min == pytest.approx(laser.range_min * MPU)
    truth = Bases(scenario).scan()[0] * MPU
    got = np.asarray(scan.ranges, dtype=float)
    assert np.array_equal(np.isinf(got), np.isinf(truth))
    assert np.isinf(got).any() and np.isfinite(got).any()
    finite = np.isfinite(truth)
    assert got[finite] == pytest.approx(truth[finite], rel=1e-7)
    assert stamp_ns(listener.messages['/clock'][-1].clock) == 0


def test_lockstep_advances_when_every_robot_answered(sim):
    sim.start()
    assert sim.k == 0
    for i in range(sim.n):
        sim.on_cmd_vel(i, Twist())
    assert sim.k == 0                           # the statuses are still missing
    for i in range(sim.n - 1):
        sim.on_status(i, status_msg('a', 'r', 'STARTUP', {'step': 1, 'stamp_ns': 0}))
    assert sim.k == 0
    sim.on_status(sim.n - 1, status_msg('a', 'r', 'STARTUP', {'step': 1, 'stamp_ns': 7}))
    assert sim.k == 0                           # stamped for another sample
    sim.on_status(sim.n - 1, status_msg('a', 'r', 'STARTUP', {'step': 1, 'stamp_ns': 0}))
    assert sim.k == 1 and sim.t_ns == 200_000_000
    assert sim.modes[-1].tolist() == [int(Mode.STARTUP)] * sim.n


def test_commands_move_the_bases_in_si_units(sim):
    sim.start()
    sim.on_cmd_vel(0, Twist())
    for k in range(3):
        sim.on_cmd_vel(0, _twist(0.015, 0.1))
        sim.advance()
    s = sim.bases.states[0]
    dv = max(sim.scenario.motion.accel, sim.scenario.motion.decel) * sim.period
    assert s.v == pytest.approx(3 * dv)              # ramping up at the base's limit
    assert s.omega == pytest.approx(0.1)
    assert s.x > sim.scenario.robots[0].x
    assert sim.states[-1][0, 3] == s.v


def _twist(v, omega):
    msg = Twist()
    msg.linear.x = v
    msg.angular.z = omega
    return msg


def _speeds_after_one_command(ros_context, **params):
    sim = make_sim(ros_context, lockstep=False, cmd_vel_timeout=0.5, **params)
    try:
        sim.start()
        sim.on_cmd_vel(0, _twist(0.015, 0.0))       # v_max, received at t = 0
        speeds = []
        for _ in range(10):
            sim.advance()
            speeds.append(sim.bases.states[0].v)
        dv = max(sim.scenario.motion.accel, sim.scenario.motion.decel) * sim.period
        return speeds, dv
    finally:
        sim.destroy_node()


def test_cmd_vel_timeout_stops_a_base_within_one_step(ros_context):
    speeds, dv = _speeds_after_one_command(ros_context)
    # Accelerating over the steps from t = 0 and 0.2; the command expires at
    # t = 0.5, inside the step from 0.4, which ends at rest: 0.6 s after the
    # command, within 0.5 s plus one period.
    assert speeds[:2] == pytest.approx([dv, 2 * dv])
    assert speeds[2:] == [0.0] * 8


def test_cmd_vel_timeout_can_brake_within_the_deceleration_limit(ros_context):
    speeds, dv = _speeds_after_one_command(ros_context, timeout_estop=False)
    assert speeds[:3] == pytest.approx([dv, 2 * dv, 3 * dv])
    assert 0.0 < speeds[3] < speeds[2]
    assert speeds[-1] == 0.0
    assert all(b <= a for a, b in zip(speeds[2:], speeds[3:]))


def test_non_finite_commands_are_rejected(sim):
    sim.start()
    sim.on_cmd_vel(0, _twist(math.nan, 0.0))
    sim.on_cmd_vel(1, _twist(0.0, math.inf))
    assert sim.rejected == 2
    assert sim.command_for(0) == (0.0, 0.0)


def test_run_is_judged_like_a_batch_run(sim):
    sim.start()
    for _ in range(5):
        sim.advance()
    sim.on_status(2, status_msg('a', 'r', 'BACKTRACK', {'step': 5, 'stamp_ns': 800_000_000,
                                                        'backtracks': 2,
                                                        'disconnected_steps': 4}))
    result = sim.finish('test')
    assert sim.done and result.steps == 5
    assert result.states.shape == (6, sim.n, 5)
    assert result.outcome.backtracks[2] == 2
    assert result.outcome.disconnected_s[2] == pytest.approx(0.8)
    assert not result.outcome.reached


def test_a_robot_that_hears_more_than_127_neighbours_is_counted_and_recorded(sim):
    # A swarm on a dense graph: the counts are int16, as in the batch simulator.
    sim.start()
    sim.on_status(1, status_msg('a', 'r', 'SEEK', {'step': 1, 'stamp_ns': 1, 'heard_count': 300}))
    modes, heard = sim.modes_heard(sim._latest_status)
    assert heard[1] == 300 and modes[1] == int(Mode.SEEK)
    sim.advance()
    result = sim.finish('test')
    assert result.heard.dtype == np.int16


def test_markers_show_the_arena(ros_context, sim):
    listener = Listener(ros_context, [('/arena/markers', MarkerArray,
                                       sim.markers_pub.qos_profile)])
    try:
        # Transient local: a late subscriber still gets the arena.
        assert listener.spin_until(lambda: listener.messages['/arena/markers'])
    finally:
        listener.close()
    markers = listener.messages['/arena/markers'][-1].markers
    namespaces = [m.ns for m in markers]
    scenario = load_scenario(SCENARIO)
    assert namespaces.count('no_comm_zones') == len(scenario.zones)
    assert namespaces.count('obstacles') == len(scenario.obstacles)
    assert namespaces.count('robots') == scenario.n
    zone = next(m for m in markers if m.ns == 'no_comm_zones')
    assert 0.0 < zone.color.a < 1.0
    assert all(m.header.frame_id == 'map' for m in markers)


@pytest.mark.parametrize('params, name', [
    ({'scenario': 'nowhere'}, 'scenario'),
    ({'behaviour': 'random'}, 'behaviour'),
    ({'real_time_factor': 0.0}, 'real_time_factor'),
    ({'steps': 2.5}, 'steps'),
])
def test_bad_parameters_are_config_errors(ros_context, params, name):
    with pytest.raises(ConfigError, match=name):
        make_sim(ros_context, **params)


def test_the_simulator_reports_on_diagnostics_and_its_level_changes(ros_context):
    from consensus_agent.ros.topics import DIAGNOSTICS_TOPIC
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node = make_sim(ros_context, lockstep=True, lockstep_timeout=0.05)
    listener = Listener(ros_context, [(DIAGNOSTICS_TOPIC, DiagnosticArray, DEEP)])
    got = listener.messages[DIAGNOSTICS_TOPIC]
    try:
        listener.wait_matched(node.diagnostics_pub)
        node.publish_diagnostics()
        assert listener.spin_until(lambda: got)
        entry = got[-1].status[0]
        assert entry.name == '/sim' and entry.hardware_id == 'simulator'
        assert entry.level == DiagnosticStatus.OK and entry.message.startswith('waiting for')
        node.start()
        node._since -= int(1e9)                  # the step waited a second already
        node._on_check()                         # a lock-step timeout: the sim goes on
        node._on_check()                         # ... and reports the change of level
        assert listener.spin_until(lambda: got[-1].status[0].level == DiagnosticStatus.WARN)
        values = {kv.key: kv.value for kv in got[-1].status[0].values}
        assert values['lockstep_timeouts'] == '1' and values['phase'] == 'running'
        node.finish('test')
        assert listener.spin_until(lambda: got[-1].status[0].message == 'done: test')
    finally:
        listener.close()
        node.destroy_node()


def test_a_status_with_a_malformed_heard_list_does_not_stop_the_step(sim):
    # A robot's status is a peer's word: a heard list that does not parse counts
    # as nothing heard, its mode still counts, and the simulator steps on.
    sim.start()
    sim.on_status(1, status_msg('a', 'r', 'SEEK', {'step': 1, 'stamp_ns': sim.t_ns,
                                                   'heard': '2,x'}))
    assert sim._step_status[1]['heard'] == '2,x'           # taken for this step
    sim.advance()
    assert sim.k == 1
    assert sim.heard[-1][1] == 0 and sim.modes[-1][1] == int(Mode.SEEK)
