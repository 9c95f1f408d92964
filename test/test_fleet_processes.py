"""
A fleet over DDS: three agent processes started seconds apart, started and stopped together.

The test plays the three robots' bases the way rosaria2 drives a real one:
odometry from zero in each robot's own ``odom`` frame at 10 Hz, stamped with
the host clock, and ``motors_state`` (std_msgs/Bool, reliable, volatile) sent
only when it changes; robot 3's bumpers come as a std_msgs/Bool.  The agents
run the hardware scenario free-running with ``wait_for_start``; the start and
the stop are sent by the ``fleet_command`` executable, as an operator would.
Every process is stopped in a ``finally``.
"""

import os
from pathlib import Path
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

rclpy = pytest.importorskip('rclpy')

from consensus_agent.model import UnicycleState  # noqa: E402, I100
from consensus_agent.ros.messages import (  # noqa: E402
    odometry_msg, stamp_ns, status_values, time_msg)
from consensus_agent.ros.topics import (  # noqa: E402
    DIAGNOSTICS_TOPIC, FLEET_QOS, FLEET_START_TOPIC, FLEET_STOP_TOPIC, STATE_QOS)
from consensus_agent.units import UnitScale  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from harness import free_domain, stop_processes  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Bool, Header  # noqa: E402

SCALE = UnitScale(0.001)
IDS = (1, 2, 3)
PERIOD = 0.2
#: rosaria2's motors_state publisher: depth 100, reliable, volatile.
MOTORS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: Seconds between starting one agent process and the next.
STAGGER = 2.0
STARTUP_TIMEOUT = 60.0


class Bases:
    """The three robots' drivers and an operator's view, in this process."""

    def __init__(self, domain):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('bases', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.odom_pubs = {i: n.create_publisher(Odometry, '/robot%d/odom' % i, STATE_QOS)
                          for i in IDS}
        self.motors_pub = n.create_publisher(Bool, '/robot2/motors_state', MOTORS_QOS)
        self.bumper_pub = n.create_publisher(Bool, '/robot3/bumper_state', STATE_QOS)
        self.cmds = {i: [] for i in IDS}          # (host s, v, omega)
        self.statuses = {i: [] for i in IDS}      # (host s, values)
        self.broadcasts = dict.fromkeys(IDS, 0)
        self.diagnostics = []                     # (name, level, values)
        self.fleet = {}                           # topic -> stamp (s)
        for i in IDS:
            n.create_subscription(Twist, '/robot%d/cmd_vel' % i,
                                  lambda m, i=i: self.cmds[i].append(
                                      (time.time(), m.linear.x, m.angular.z)), STATE_QOS)
            n.create_subscription(DiagnosticStatus, '/robot%d/consensus/status' % i,
                                  lambda m, i=i: self.statuses[i].append(
                                      (time.time(), status_values(m))), STATE_QOS)
            n.create_subscription(PoseStamped, '/robot%d/consensus/pose' % i,
                                  lambda m, i=i: self._count(i), STATE_QOS)
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                              STATE_QOS)
        self.stop_pub = n.create_publisher(Header, FLEET_STOP_TOPIC, FLEET_QOS)
        for topic in (FLEET_START_TOPIC, FLEET_STOP_TOPIC):
            n.create_subscription(Header, topic, lambda m, t=topic: self.fleet.__setitem__(
                t, stamp_ns(m.stamp) * 1e-9), FLEET_QOS)
        self._next_odom = 0.0

    def _count(self, robot):
        self.broadcasts[robot] += 1

    def _on_diagnostics(self, msg):
        for entry in msg.status:
            self.diagnostics.append((entry.name, entry.level, status_values(entry)))

    def spin(self, seconds, until=None):
        """Publish odometry at 10 Hz and spin for ``seconds``; True once ``until()`` holds."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if time.monotonic() >= self._next_odom:
                stamp = time.time_ns()
                for i, pub in self.odom_pubs.items():
                    # rosaria2: the pose since power-on, in the robot's own odom frame.
                    pub.publish(odometry_msg(UnicycleState(0.0, 0.0, 0.0), stamp, SCALE, i,
                                             frame_id='robot%d/odom' % i))
                self._next_odom = time.monotonic() + 0.1
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until is None

    def latest(self, robot):
        return self.statuses[robot][-1][1] if self.statuses[robot] else {}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _env(domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env.setdefault('AMENT_PREFIX_PATH', str(Path(sys.executable).parent.parent))
    return env


def start_agent(robot, domain, log):
    extra = ['-p', 'bumper_topic:=bumper_state', '-p', 'bumper_type:=std_msgs/msg/Bool'] \
        if robot == 3 else []
    return subprocess.Popen(
        [str(Path(sys.executable).with_name('agent')), '--ros-args', '-r',
         '__ns:=/robot%d' % robot, '-p', 'id:=%d' % robot, '-p',
         'scenario:=hardware_three_robots', '-p', 'wait_for_start:=true', '-p',
         'use_laser:=false', *extra], env=_env(domain), stdout=log, stderr=subprocess.STDOUT)


def fleet_command(bases, domain, *args):
    """Run the fleet_command executable while the bases go on; return (status, output)."""
    proc = subprocess.Popen([str(Path(sys.executable).with_name('fleet_command')), *args],
                            env=_env(domain), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert bases.spin(90.0, lambda: proc.poll() is not None), 'fleet_command hangs'
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, proc.stdout.read()


def first_step_stamp(bases, robot):
    for _, values in bases.statuses[robot]:
        if values.get('step') == '1':
            return int(values['stamp_ns']) * 1e-9
    return None


def zero_after(bases, robot, since, until=None):
    """Return the commands of ``robot`` that arrived after ``since`` (host s), and if all are 0."""
    cmds = [(t, v, w) for t, v, w in bases.cmds[robot]
            if t > since and (until is None or t <= until)]
    return cmds, all(v == 0.0 and w == 0.0 for _, v, w in cmds)


def test_three_agents_started_apart_begin_together_and_stop_together(tmp_path):
    domain = free_domain()
    bases = Bases(domain)
    logs, procs = [], []
    try:
        for robot in IDS:
            log = open(tmp_path / ('agent%d.log' % robot), 'w')
            logs.append(log)
            procs.append(start_agent(robot, domain, log))
            bases.spin(STAGGER)

        def all_waiting():
            return all(bases.latest(i).get('fleet') == 'waiting' for i in IDS) and \
                all(bases.broadcasts[i] >= 3 for i in IDS)

        assert bases.spin(STARTUP_TIMEOUT, all_waiting), (
            [bases.latest(i) for i in IDS],
            [(tmp_path / ('agent%d.log' % i)).read_text()[-1500:] for i in IDS])
        # Waiting in STARTUP: broadcasting, not stepping, and saying why at level OK.
        assert all(bases.latest(i)['step'] == '0' for i in IDS)
        assert all(bases.latest(i)['hold'] == 'waiting for the fleet start' for i in IDS)
        before = {i: bases.broadcasts[i] for i in IDS}
        bases.spin(1.0)
        assert all(bases.broadcasts[i] > before[i] for i in IDS)     # still broadcasting

        # The start: fleet_command runs in a process of its own, as an operator's would.
        code, out = fleet_command(bases, domain, 'start', '--delay', '3', '--ids', '1,2,3',
                                  '--timeout', '30')
        assert code == 0 and 'obeyed by robots 1,2,3' in out, out
        t0 = bases.fleet[FLEET_START_TOPIC]
        assert bases.spin(10.0, lambda: all(first_step_stamp(bases, i) for i in IDS))
        firsts = {i: first_step_stamp(bases, i) for i in IDS}
        # Step 1 at the start time on every robot, whenever its process was started.
        print('step 1 after the start time, ms:',
              {i: round((firsts[i] - t0) * 1e3, 1) for i in IDS})
        assert all(t0 <= firsts[i] < t0 + PERIOD for i in IDS), (t0, firsts)
        assert max(firsts.values()) - min(firsts.values()) < PERIOD / 2, firsts
        for i in IDS:
            early = [v for t, v in bases.statuses[i] if int(v['stamp_ns']) * 1e-9 < t0]
            assert all(v['step'] == '0' for v in early), i
        bases.spin(2.0)

        # Motors off on robot 2: it holds within a period, the others go on.
        bases.motors_pub.publish(Bool(data=True))           # rosaria2's first message
        bases.spin(0.5)
        off_at = time.time()
        bases.motors_pub.publish(Bool(data=False))
        assert bases.spin(5.0, lambda: bases.latest(2).get('hold') == 'motors off')
        bases.spin(1.5)
        cmds, zero = zero_after(bases, 2, off_at + PERIOD)
        assert cmds and zero, cmds[:5]
        steps = int(bases.latest(1)['step'])
        cmds1, zero1 = zero_after(bases, 1, off_at + PERIOD)
        assert not zero1 and int(bases.latest(1)['step']) >= steps
        held_step = int(bases.latest(2)['step'])
        bases.motors_pub.publish(Bool(data=True))
        assert bases.spin(5.0, lambda: int(bases.latest(2).get('step', '0')) > held_step)
        assert bases.latest(2)['hold'] == ''

        # A bumper hit on robot 3: it holds, at level ERROR on /diagnostics.
        hit_at = time.time()
        bases.bumper_pub.publish(Bool(data=True))
        assert bases.spin(5.0, lambda: bases.latest(3).get('hold', '').startswith('bumper'))
        bases.bumper_pub.publish(Bool(data=False))
        bases.spin(1.5)
        cmds, zero = zero_after(bases, 3, hit_at + PERIOD)
        assert cmds and zero, cmds[:5]
        robot3 = [level for name, level, values in bases.diagnostics
                  if values.get('id') == '3' and values.get('hold', '').startswith('bumper')]
        assert robot3 and all(level == DiagnosticStatus.ERROR for level in robot3)

        # The fleet stop from a publisher already matched: every command is zero
        # within one period of sending it, and stays zero.
        stop_at = time.time()
        bases.stop_pub.publish(Header(stamp=time_msg(time.time_ns())))
        bases.spin(2.0)
        for i in IDS:
            cmds, zero = zero_after(bases, i, stop_at + PERIOD)
            assert len(cmds) >= 5 and zero, (i, cmds[:5])
            assert bases.latest(i)['fleet'] == 'stopped'

        # A start after the stop resumes every robot and clears robot 3's bumper hold.
        code, out = fleet_command(bases, domain, 'start', '--delay', '1', '--ids', '1,2,3',
                                  '--timeout', '30')
        assert code == 0 and 'obeyed by robots 1,2,3' in out, out
        assert all(bases.latest(i)['hold'] == '' for i in IDS)

        # fleet_command stop: obeyed by all; the levels on /diagnostics say so.
        code, out = fleet_command(bases, domain, 'stop', '--ids', '1,2,3', '--timeout', '30')
        assert code == 0 and 'obeyed by robots 1,2,3' in out, out
        bases.spin(1.5)
        levels = {values.get('id'): (level, values.get('fleet'))
                  for name, level, values in bases.diagnostics}
        assert all(levels[str(i)] == (DiagnosticStatus.WARN, 'stopped') for i in IDS), levels
        # fleet_command status reads the fleet back (each robot's status or
        # /diagnostics), waiting for every robot asked for to be discovered ...
        code, out = fleet_command(bases, domain, 'status', '--ids', '1,2,3', '--time', '2')
        assert code == 0 and out.count('fleet stopped') == 3, out
        # ... and names one that is not there, exit 1.  (Robot 4 is never heard,
        # so this waits the whole timeout: long enough that a new process on a
        # loaded machine still discovers robots 1-3; 3 s was not, once, in CI.)
        code, out = fleet_command(bases, domain, 'status', '--ids', '1,2,3,4', '--time', '1',
                                  '--timeout', '10')
        assert code == 1 and out.count('fleet stopped') == 3, out
        assert 'robot 4: no status' in out and 'robots 4 not heard within 10 s' in out, out
    finally:
        bases.close()
        stop_processes(procs)
        for log in logs:
            log.close()
