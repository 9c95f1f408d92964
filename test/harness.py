"""Helpers shared by the tests (and benchmarks) that start real processes over DDS."""

import math
import os
import random
import signal
import subprocess
import time

_USED_DOMAINS = set()


def free_domain() -> int:
    """Return a ROS_DOMAIN_ID in 1..99 not used by this session or earlier in this process."""
    session = os.environ.get('ROS_DOMAIN_ID')
    while True:
        domain = random.randint(1, 99)
        if str(domain) != session and domain not in _USED_DOMAINS:
            _USED_DOMAINS.add(domain)
            return domain


def stop_processes(procs, grace: float = 3.0) -> None:
    """SIGINT every process still running, then SIGKILL what is left after ``grace`` s."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def empty_scan(stamp_ns: int, beams: int = 181):
    """Return a LaserScan over -90..90 degrees stamped ``stamp_ns`` with nothing in range."""
    from sensor_msgs.msg import LaserScan
    msg = LaserScan()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.angle_min = -math.pi / 2.0
    msg.angle_increment = math.pi / (beams - 1)
    msg.angle_max = math.pi / 2.0
    msg.range_max = 0.3
    msg.ranges = [math.inf] * beams
    return msg
