"""
``ros2 run consensus_agent agent`` from a colcon install, stopped by a signal.

The package is built with ``colcon build`` into a temporary workspace; with
``AMENT_PREFIX_PATH`` on that install the ament index finds it, and
``<prefix>/lib/consensus_agent/agent`` is exactly what ``ros2 run`` would
start.  This test plays the robot (odometry, an empty scan and the three
neighbours' broadcasts, on the wall clock), sees the agent's parameters take
effect in its status, sends SIGINT or SIGTERM and checks that the last
``cmd_vel`` it published is exactly zero and that it exits with status 0
within 2 s.
"""

import importlib.util
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

rclpy = pytest.importorskip('rclpy')

from consensus_agent.model import UnicycleState  # noqa: E402, I100
from consensus_agent.ros.messages import (  # noqa: E402
    odometry_msg, pose_stamped_msg, status_values)
from consensus_agent.ros.topics import SENSOR_QOS, STATE_QOS  # noqa: E402
from consensus_agent.units import UnitScale  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from harness import free_domain  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'consensus_agent'
SCALE = UnitScale(0.001)
OWN = (86.0, 244.0)                                   # robot 1 of start set I, px
PEERS = {2: (117.0, 663.0), 4: (1084.0, 127.0), 6: (326.0, 80.0)}


def _clean_env(**extra):
    env = {key: value for key, value in os.environ.items()
           if key not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH')}
    env.update(extra)
    return env


@pytest.fixture(scope='module')
def install_prefix(tmp_path_factory):
    """Build the package with colcon into a temporary workspace; return its prefix."""
    if importlib.util.find_spec('colcon_core') is None:
        pytest.skip('colcon is not importable (pip install colcon-common-extensions)')
    work = tmp_path_factory.mktemp('colcon')
    proc = subprocess.run(
        [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
         'sys.exit(main())', 'build', '--base-paths', str(REPO_ROOT),
         '--build-base', str(work / 'build'), '--install-base', str(work / 'install'),
         '--packages-select', PACKAGE, '--event-handlers', 'console_cohesion+'],
        cwd=str(work), env=_clean_env(), timeout=240, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    assert proc.returncode == 0, proc.stdout[-6000:]
    install = work / 'install'
    layout = (install / '.colcon_install_layout').read_text().strip()
    return install / PACKAGE if layout == 'isolated' else install


def _run_env(prefix: Path, domain: int):
    """Return the environment of a shell that sourced the install's setup file."""
    site = next(prefix.glob('lib/python3*/site-packages'))
    env = _clean_env(AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site),
                     ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    if not env.get('ROS_LOCALHOST_ONLY'):
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def test_ament_index_finds_the_installed_agent(install_prefix, monkeypatch):
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install_prefix))
    prefix = Path(get_package_prefix(PACKAGE))
    assert prefix.resolve() == install_prefix.resolve()
    for exe in ('agent', 'sim', 'fleet', 'swarm'):
        assert os.access(prefix / 'lib' / PACKAGE / exe, os.X_OK)
    assert (prefix / 'share' / PACKAGE / 'config' / 'agents.yaml').is_file()


class FakeRobot:
    """Odometry, an empty scan and the neighbours' broadcasts at 10 Hz, wall clock."""

    def __init__(self, domain: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('fake_robot', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.cmd_vel, self.status = [], []
        self.node.create_subscription(Twist, '/robot1/cmd_vel', self.cmd_vel.append, deep)
        self.node.create_subscription(DiagnosticStatus, '/robot1/consensus/status',
                                      self.status.append, deep)
        self.odom_pub = self.node.create_publisher(Odometry, '/robot1/odom', STATE_QOS)
        self.scan_pub = self.node.create_publisher(LaserScan, '/robot1/scan', SENSOR_QOS)
        self.peer_pubs = {j: self.node.create_publisher(
            PoseStamped, '/robot%d/consensus/pose' % j, STATE_QOS) for j in PEERS}
        self.node.create_timer(0.1, self.publish)

    def publish(self):
        now = self.node.get_clock().now().nanoseconds
        self.odom_pub.publish(odometry_msg(UnicycleState(*OWN, 0.0), now, SCALE, 1))
        scan = LaserScan()
        scan.header.stamp.sec, scan.header.stamp.nanosec = divmod(now, 10 ** 9)
        scan.header.frame_id = 'robot1/base_laser'
        scan.angle_min, scan.angle_max = -math.pi / 2.0, math.pi / 2.0
        scan.angle_increment = math.pi / 180.0
        scan.range_max = 0.3
        scan.ranges = [math.inf] * 181
        self.scan_pub.publish(scan)
        for j, xy in PEERS.items():
            self.peer_pubs[j].publish(pose_stamped_msg(xy[0], xy[1], 0.0, now, SCALE))

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _configured(robot):
    for msg in robot.status:
        values = status_values(msg)
        if values.get('id') == '1' and values.get('behaviour') == 'history' and \
                values.get('step', '0') != '0':
            return True
    return False


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_agent_stops_the_robot_and_exits_cleanly_on_a_signal(
        install_prefix, tmp_path, signum):
    domain = free_domain()
    exe = install_prefix / 'lib' / PACKAGE / 'agent'
    robot = FakeRobot(domain)
    log_path = tmp_path / 'agent.log'
    proc = None
    try:
        with log_path.open('w') as log:
            proc = subprocess.Popen(
                [str(exe), '--ros-args', '-p', 'id:=1', '-p', 'behaviour:=history'],
                env=_run_env(install_prefix, domain), stdout=log, stderr=subprocess.STDOUT,
                cwd=str(tmp_path))
        moving = robot.spin_until(
            lambda: _configured(robot) and any(m.linear.x > 0.0 for m in robot.cmd_vel), 30.0)
        assert moving, 'the agent never drove:\n' + log_path.read_text()[-3000:]
        assert proc.poll() is None
        # A robot's agent runs the numpy kernels: numba (installed here) is not loaded.
        maps = Path('/proc/%d/maps' % proc.pid).read_text()
        assert 'llvmlite' not in maps and '/numba/' not in maps, 'the agent loaded numba'
        sent_before = len(robot.cmd_vel)
        proc.send_signal(signum)
        signalled = time.monotonic()
        robot.spin_until(lambda: proc.poll() is not None, 5.0)
        elapsed = time.monotonic() - signalled
        robot.spin_until(lambda: False, 0.3)               # drain what is still queued
        assert proc.returncode == 0, log_path.read_text()[-3000:]
        assert elapsed < 2.0, 'took %.2f s to exit' % elapsed
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        robot.close()
    assert len(robot.cmd_vel) > sent_before
    last = robot.cmd_vel[-1]
    assert (last.linear.x, last.linear.y, last.linear.z) == (0.0, 0.0, 0.0)
    assert (last.angular.x, last.angular.y, last.angular.z) == (0.0, 0.0, 0.0)
    log = log_path.read_text()
    assert 'agent 1 (/robot1/agent)' in log and 'behaviour history' in log
    assert '%s: zero cmd_vel sent' % signal.Signals(signum).name in log
    assert 'Traceback' not in log


@pytest.mark.parametrize('args, name', [
    (['-p', 'id:=1', '-p', 'period:=1'], 'period'),
    (['-p', 'id:=1', '-p', 'scenario:=no_such_scenario'], 'scenario'),
    (['-p', 'behaviour:=history'], 'id'),
], ids=['int-for-double', 'unknown-scenario', 'no-id'])
def test_bad_parameters_exit_2_with_one_clear_error(install_prefix, tmp_path, args, name):
    exe = install_prefix / 'lib' / PACKAGE / 'agent'
    proc = subprocess.run([str(exe), '--ros-args', *args],
                          env=_run_env(install_prefix, random.randint(1, 99)),
                          cwd=str(tmp_path), timeout=60, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    assert proc.returncode == 2, proc.stdout
    errors = [line for line in proc.stdout.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and "parameter '%s'" % name in errors[0], proc.stdout
    assert 'Traceback' not in proc.stdout
