"""
The paper's hardware experiment over DDS, on the wall clock, against the simulator's base models.

Each agent is a process started by ``scripts/run_robot_agent.sh`` (the
real-robot settings), the simulator a process with base models: robot 1 a
PatrolBot behind rosaria2's interface, robots 2 and 3 BeagleBone robots
without a laser.  The demo script runs the whole experiment; the frame
tests start the processes themselves to set true start poses, pose sources
and restarts.
"""

import csv
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from harness import free_domain, stop_processes
import pytest

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / 'scripts' / 'run_hardware_demo.sh'
AGENT_SCRIPT = REPO / 'scripts' / 'run_robot_agent.sh'
SIM = Path(sys.prefix) / 'bin' / 'sim'
#: The BeagleBone robots' odometry drifts at least this much per metre in a run (ours:
#: the model drifts some 10-40 mm/m, by how much of the path is straight).  Measured on
#: the largest error of the run: the final one can come back near zero when the robot
#: turns (a run ended at 1.9 mm/m final error after 30 mm on the way).
MIN_RUN_DRIFT_PER_M = 0.003


def run_demo(out: Path, *args, timeout: float = 280.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()))
    return subprocess.run(['bash', str(DEMO), '--out', str(out), '--timeout', '240', *args],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=timeout)


def trajectory(path: Path):
    """Return {agent id: [(t, x, y, v), ...]} of a trajectory.csv."""
    out = {}
    with path.open() as handle:
        for row in csv.DictReader(handle):
            out.setdefault(int(row['agent']), []).append(
                (float(row['t']), float(row['x']), float(row['y']), float(row['v'])))
    return out


def check_demo(out: Path, proc, scenario: str, behaviour: str) -> dict:
    assert proc.returncode == 0, proc.stdout[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['scenario'] == scenario and summary['behaviour'] == behaviour
    outcome = summary['outcome']
    assert outcome['reached'], outcome
    assert summary['base_models'] == ['patrolbot', 'beaglebone', 'beaglebone']
    # The laser-less robots drove, and contacts are reported (laser-less robots
    # do not avoid each other: the paper's BeagleBone robots had no avoidance).
    assert min(outcome['path_length'][1:]) > 1000.0          # px = mm
    assert outcome['collisions'] == len(summary['contact_events'])
    assert set(outcome['contacts']['by_kind']) == {'robot', 'obstacle', 'wall'}
    drift = summary['odometry_drift']
    assert drift['1']['final_error_m'] < 1e-6                # the PatrolBot's exact encoders
    for rid in ('2', '3'):
        assert drift[rid]['path_m'] > 1.0
        assert drift[rid]['max_error_m'] >= MIN_RUN_DRIFT_PER_M * drift[rid]['path_m'], drift
    rows = trajectory(out / 'trajectory.csv')
    assert sorted(rows) == [1, 2, 3] and len(rows[1]) == outcome['steps_run'] + 1
    assert (out / 'odometry.csv').exists()
    assert (out / 'hardware_demo.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # The agents ran with run_robot_agent.sh's settings: no laser on robots 2 and 3.
    assert 'use_laser false' in (out / 'logs' / 'agent2.log').read_text()
    assert 'lms2xx_1_laserscan' in (out / 'logs' / 'agent1.log').read_text()
    # The broadcasts between robots go best effort, as over a lossy radio.
    assert all('broadcasts best_effort' in (out / 'logs' / ('agent%d.log' % i)).read_text()
               for i in (1, 2, 3))
    return summary


def test_hardware_demo_converges(tmp_path):
    """One wall-clock run in the default selection: the plain hardware cell."""
    out = tmp_path / 'demo'
    check_demo(out, run_demo(out), 'hardware_three_robots', 'backtracking')


@pytest.mark.slow
@pytest.mark.parametrize('zones, behaviour', [
    (False, 'history'), (True, 'backtracking'), (True, 'history')])
def test_hardware_demo_cells_converge(tmp_path, zones, behaviour):
    out = tmp_path / 'demo'
    args = ['--behaviour', behaviour] + (['--zones'] if zones else [])
    check_demo(out, run_demo(out, *args),
               'hardware_three_robots_zones' if zones else 'hardware_three_robots', behaviour)


@pytest.mark.slow
def test_an_agent_stuck_on_its_way_up_fails_the_demo_with_its_stack(tmp_path):
    # A prefix whose agent executable is robot 2's stand-in, stuck before its
    # first line (as a start-up hang inside DDS would leave it), and the real
    # agent for the others; the simulator is the real one, from the venv.
    real = Path(sys.prefix) / 'lib' / 'consensus_agent'
    fake = tmp_path / 'prefix'
    (fake / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (fake / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'consensus_agent').touch()
    (fake / 'lib' / 'consensus_agent').mkdir(parents=True)
    agent = fake / 'lib' / 'consensus_agent' / 'agent'
    agent.write_text('#!/usr/bin/env bash\n'
                     'case " $* " in *" id:=2 "*) exec %s -c "import time; time.sleep(600)" ;; '
                     'esac\nexec %s "$@"\n' % (sys.executable, real / 'agent'))
    agent.chmod(0o755)
    (fake / 'lib' / 'consensus_agent' / 'sim').symlink_to(real / 'sim')
    out = tmp_path / 'demo'
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()),
               AMENT_PREFIX_PATH='%s:%s' % (fake, os.environ.get('AMENT_PREFIX_PATH', '')))
    started = time.monotonic()
    proc = subprocess.run(['bash', str(DEMO), '--out', str(out), '--start-timeout', '12',
                           '--timeout', '120'], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=150)
    assert proc.returncode == 1, proc.stdout[-3000:]
    assert time.monotonic() - started < 100            # it gave up, not the time limit
    assert 'the fleet start was not obeyed' in proc.stdout
    assert 'agent2 (pid' in proc.stdout and 'wrote nothing since it started' in proc.stdout
    # The stuck agent's stack, from faulthandler, shown and in its log.
    assert 'Fatal Python error: Aborted' in proc.stdout, proc.stdout[-3000:]
    assert 'File "<string>", line 1' in (out / 'logs' / 'agent2.log').read_text()
    # The agents that did come up were not taken for stuck ones.
    assert 'agent1 (pid' not in proc.stdout and 'agent3 (pid' not in proc.stdout


def _wait_for(path: Path, text: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.2)
    return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its parent) is gone too.
    try:
        return Path('/proc/%d/stat' % pid).read_text().split(') ')[1][0] != 'Z'
    except (OSError, IndexError):
        return False


@pytest.mark.slow
@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_interrupting_the_demo_leaves_no_process_behind(tmp_path, how):
    out = tmp_path / 'demo'
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()))
    proc = subprocess.Popen(['bash', str(DEMO), '--out', str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        assert _wait_for(out / 'logs' / 'sim.log', 'sim: running', 60.0), 'never ran'
        time.sleep(2.0)
        if how == 'ctrl-c':
            os.killpg(proc.pid, signal.SIGINT)      # a terminal's Ctrl-C: the whole group
        else:
            proc.send_signal(signal.SIGTERM)        # the script alone
        stdout, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == (130 if how == 'ctrl-c' else 143), stdout
    pids = [int(p) for p in re.findall(r'\(pids ([\d ]+)\)', stdout)[0].split()] + \
        [int(re.findall(r'sim \(pid (\d+)\)', stdout)[0])]
    assert len(pids) == 4
    time.sleep(0.5)
    assert not [pid for pid in pids if _alive(pid)], stdout
    # The simulator wrote what it had on its way out.
    assert json.loads((out / 'summary.json').read_text())['outcome']['steps_run'] > 0


# --------------------------------------------------------------------------- frames

class Run:
    """The simulator and three agent processes, and a listener in the test."""

    def __init__(self, tmp_path: Path, scenario: str, sim_params=(), agent_env=None,
                 topics=()):
        import rclpy
        from rclpy.context import Context
        self.domain = free_domain()
        self.out = tmp_path / 'run'
        self.out.mkdir()
        # These runs test frames and drivers, not the fleet's start: the agents step at once.
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain), SCENARIO=scenario,
                   WAIT_FOR_START='false')
        self.procs = []
        args = [str(SIM), '--ros-args', '-p', 'scenario:=%s' % scenario,
                '-p', 'out_dir:=%s' % self.out, '-p', 'write_figures:=false']
        for item in sim_params:
            args += ['-p', item]
        self.sim = subprocess.Popen(args, env=env, stdout=(self.out / 'sim.out').open('w'),
                                    stderr=subprocess.STDOUT)
        self.procs.append(self.sim)
        for rid in (1, 2, 3):
            extra = dict(env, **(agent_env or {}).get(rid, {}))
            self.procs.append(subprocess.Popen(
                ['bash', str(AGENT_SCRIPT), str(rid)], env=extra,
                stdout=(self.out / ('agent%d.log' % rid)).open('w'), stderr=subprocess.STDOUT))
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node('observer', context=self.context)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages = {}
        for topic, kind, qos in topics:
            self.messages[topic] = []
            self.node.create_subscription(kind, topic, self.messages[topic].append, qos)

    def spin(self, seconds: float, until=None) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and self.sim.poll() is None:
            self.executor.spin_once(timeout_sec=0.05)
            if until is not None and until():
                return

    def close(self) -> None:
        import rclpy
        stop_processes(self.procs, grace=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def summary(self) -> dict:
        return json.loads((self.out / 'summary.json').read_text())

    def log(self, rid: int) -> str:
        return (self.out / ('agent%d.log' % rid)).read_text()


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _angle(a: float) -> float:
    return abs(math.atan2(math.sin(a), math.cos(a)))


@pytest.fixture
def headings(tmp_path):
    """Return the hardware scenario with non-zero start headings."""
    path = tmp_path / 'headings.yaml'
    path.write_text('name: hardware_headings\nextends: %s\nrobots:\n  start:\n'
                    '    - [250, 250, 30]\n    - [300, 2700, -45]\n    - [2700, 2700, -150]\n'
                    % (REPO / 'config' / 'hardware_three_robots.yaml'))
    return str(path)


#: The true starts: 100 mm and 10 degrees off the scenario's (robots 1 and 2 are told
#: with start_pose, robot 3 is not: the control).
def _off(x, y, yaw_deg, direction_deg):
    d = math.radians(direction_deg)
    return [round(x + 0.1 * math.cos(d), 6), round(y + 0.1 * math.sin(d), 6),
            round(math.radians(yaw_deg + 10.0), 6)]


TRUE = {1: _off(0.25, 0.25, 30, 0), 2: _off(0.3, 2.7, -45, -90), 3: _off(2.7, 2.7, -150, 180)}
#: The agent's map pose against the truth: the PatrolBot's odometry is exact, so only
#: message rounding is left; the BeagleBone's drifts (at most 20 mm + 5 % of the path).
PATROLBOT_TOLERANCE_M, PATROLBOT_TOLERANCE_RAD = 0.001, math.radians(0.1)


@pytest.mark.slow
def test_start_pose_puts_the_agents_map_pose_on_the_truth(tmp_path, headings):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    topics = []
    for rid in (1, 2, 3):
        topics += [('/robot%d/consensus/pose' % rid, PoseStamped, qos_profile_sensor_data),
                   ('/robot%d/ground_truth' % rid, Odometry, qos_profile_sensor_data)]
    true_starts = '{%s}' % ', '.join('%d: %s' % (rid, pose) for rid, pose in TRUE.items())
    run = Run(tmp_path, headings, sim_params=['true_starts:="%s"' % true_starts, 'steps:=60'],
              agent_env={rid: {'START_POSE': str(TRUE[rid])} for rid in (1, 2)},
              topics=topics)
    try:
        run.spin(60.0)
        assert run.sim.wait(timeout=30) == 0
    finally:
        run.close()
    for rid in (1, 2, 3):
        truth = {(m.header.stamp.sec, m.header.stamp.nanosec): m
                 for m in run.messages['/robot%d/ground_truth' % rid]}
        pairs = [(b, truth[(b.header.stamp.sec, b.header.stamp.nanosec)])
                 for b in run.messages['/robot%d/consensus/pose' % rid]
                 if (b.header.stamp.sec, b.header.stamp.nanosec) in truth]
        assert len(pairs) > 30, 'robot %d: %d broadcasts matched' % (rid, len(pairs))
        path, last, errors = 0.0, None, []
        for broadcast, true in pairs:
            p, q = broadcast.pose.position, true.pose.pose.position
            if last is not None:
                path += math.hypot(q.x - last[0], q.y - last[1])
            last = (q.x, q.y)
            error = math.hypot(p.x - q.x, p.y - q.y)
            turn = _angle(_yaw(broadcast.pose.orientation) - _yaw(true.pose.pose.orientation))
            if rid == 1:
                assert error <= PATROLBOT_TOLERANCE_M and turn <= PATROLBOT_TOLERANCE_RAD
            elif rid == 2:
                assert error <= 0.02 + 0.05 * path, (error, path)
            errors.append(error)
        assert path > 0.3, 'robot %d did not move' % rid
        if rid == 3:                 # not told: off by the 100 mm it was put off by
            assert errors[0] == pytest.approx(0.1, abs=0.002) and min(errors) > 0.05


@pytest.mark.slow
def test_zero_odometry_with_pose_source_map_is_an_error_not_a_consensus(tmp_path):
    run = Run(tmp_path, 'hardware_three_robots', sim_params=['steps:=25'],
              agent_env={rid: {'POSE_SOURCE': 'map'} for rid in (1, 2, 3)})
    try:
        run.spin(40.0)
        assert run.sim.wait(timeout=30) == 0
    finally:
        run.close()
    outcome = run.summary()['outcome']
    assert not outcome['reached']
    assert max(outcome['path_length']) == 0.0
    for rid, frame in ((1, 'robot1/odom'), (2, 'odom'), (3, 'odom')):
        log = run.log(rid)
        assert 'holding for good' in log and repr(frame) in log and 'pose_source map' in log


@pytest.mark.slow
def test_a_driver_restart_mid_run_makes_the_robot_hold(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    run = Run(tmp_path, 'hardware_three_robots', sim_params=['steps:=90'],
              topics=[('/robot2/consensus/status', DiagnosticStatus, qos)])
    try:
        client = run.node.create_client(Trigger, '/sim/robot2/restart_driver')
        assert client.wait_for_service(timeout_sec=30.0)
        # Once robot 2 is under way (its status says SEEK for a few seconds).
        run.spin(60.0, until=lambda: sum(m.message == 'SEEK' for m in
                                         run.messages['/robot2/consensus/status']) > 25)
        future = client.call_async(Trigger.Request())
        run.executor.spin_until_future_complete(future, timeout_sec=10.0)
        reply = future.result()
        assert reply.success, reply.message
        t_restart = float(re.search(r't = ([\d.]+) s', reply.message).group(1))
        run.spin(40.0)
        assert run.sim.wait(timeout=30) == 0
    finally:
        run.close()
    statuses = run.messages['/robot2/consensus/status']
    holds = [s for s in statuses
             if 'odometry jumped' in {kv.key: kv.value for kv in s.values}.get('hold', '')]
    assert holds and holds[-1].level == DiagnosticStatus.ERROR
    assert 'odometry jumped' in run.log(2)
    rows = trajectory(run.out / 'trajectory.csv')[2]
    after = [(x, y) for t, x, y, v in rows if t >= t_restart + 1.5]
    assert len(after) > 10
    assert max(math.hypot(x - after[0][0], y - after[0][1]) for x, y in after) < 1.0  # px
    assert rows[-1][3] == 0.0
