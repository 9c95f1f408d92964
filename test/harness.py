"""Helpers shared by the tests (and benchmarks) that start real processes over DDS."""

import math
import os
import random
import signal
import subprocess
import time

#: The domains handed out by this process, oldest first.
_USED_DOMAINS = []
#: How many of the newest stay taken when a worker's share is used up: more
#: than the runs one test keeps on their own domains at once.
KEEP_RECENT = 8


def xdist_worker() -> tuple:
    """Return this pytest-xdist worker's index and the count of workers (0, 1 without xdist)."""
    name = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    index = int(name[2:]) if name.startswith('gw') and name[2:].isdigit() else 0
    return index % max(count, 1), max(count, 1)


def session_domains() -> set:
    """Return the ROS_DOMAIN_IDs of the test session's processes, every worker's (as str)."""
    taken = os.environ.get('CONSENSUS_TEST_SESSION_DOMAINS', '')
    return {d for d in taken.split(',') if d} | {os.environ.get('ROS_DOMAIN_ID', '')}


def free_domain() -> int:
    """
    Return a ROS_DOMAIN_ID in 1..99 that no other test of this session uses.

    It is none of the session's own domains (every worker's) and, under
    pytest-xdist, one of this worker's share of 1..99 (those equal to its
    index modulo the count of workers), so tests on two workers never meet on
    one domain.  Within a process each comes once, until the share is used
    up: then the domains of the earlier tests, whose processes are gone, are
    handed out again, the newest :data:`KEEP_RECENT` (or half the share) kept.
    """
    index, count = xdist_worker()
    session = session_domains()
    share = [d for d in range(1, 100) if d % count == index and str(d) not in session]
    if not share:
        raise RuntimeError('no ROS_DOMAIN_ID in 1..99 is left for worker %d of %d'
                           % (index, count))
    fresh = [d for d in share if d not in _USED_DOMAINS]
    if not fresh:
        keep = min(KEEP_RECENT, len(share) // 2)
        del _USED_DOMAINS[:len(_USED_DOMAINS) - keep]
        fresh = [d for d in share if d not in _USED_DOMAINS]
    domain = random.choice(fresh)
    _USED_DOMAINS.append(domain)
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
