"""
Shared pytest setup.

Makes the source tree importable, gives a test run the environment that
scripts/test.sh sets (so plain ``pytest`` behaves the same), skips tests marked
``ros`` where rclpy is missing (unless CONSENSUS_REQUIRE_ROS=1, as in
scripts/test.sh and CI, where they must run), and offers a private rclpy
context and the list of paths to lint as fixtures.
"""

import importlib.util
import os
from pathlib import Path
import random
import signal
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

# Before any message module is imported: they read it at import time.
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
# Under pytest-xdist (scripts/test.sh runs the suite on two workers) every
# worker takes a domain of its own: the session's, plus the worker's index
# (modulo 233, the domains Fast DDS can map to ports).  Each worker records all
# of them, so that harness.free_domain hands none of them out.
if os.environ.get('PYTEST_XDIST_WORKER'):
    from harness import xdist_worker     # noqa: E402 (this folder is on sys.path)
    _INDEX, _COUNT = xdist_worker()
    _BASE = int(os.environ.get('CONSENSUS_TEST_BASE_DOMAIN', os.environ['ROS_DOMAIN_ID']))
    os.environ['CONSENSUS_TEST_BASE_DOMAIN'] = str(_BASE)
    os.environ['CONSENSUS_TEST_SESSION_DOMAINS'] = ','.join(
        str((_BASE + i) % 233) for i in range(_COUNT))
    os.environ['ROS_DOMAIN_ID'] = str((_BASE + _INDEX) % 233)
if not os.environ.get('ROS_LOCALHOST_ONLY'):
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MPLBACKEND', 'Agg')

# A suite started in the background of a shell without job control (``nohup
# scripts/test.sh &``) inherits SIGINT ignored, and an ignored signal stays
# ignored across exec: every script and node it starts could not be stopped with
# Ctrl-C (bash cannot even trap it), and the tests of their Ctrl-C handling would
# fail.  A handler is reset to the default on exec, so the processes started here
# get Ctrl-C back.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

try:
    HAVE_RCLPY = importlib.util.find_spec('rclpy') is not None
except ImportError:         # an import hook refuses ROS (test_core_no_ros.py)
    HAVE_RCLPY = False

# Never linted: environments, colcon's work folders, results.
NOT_LINTED = frozenset({'.venv', 'build', 'install', 'log', 'out'})


def pytest_report_header(config):
    names = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY',
             'ROS_PYTHON_CHECK_FIELDS', 'MPLBACKEND')
    env = ' '.join('%s=%s' % (name, os.environ.get(name, '')) for name in names)
    return ['consensus_agent: %s rclpy=%s' % (env, 'yes' if HAVE_RCLPY else 'no')]


def pytest_collection_modifyitems(config, items):
    # The tests of processes over DDS wait in real time: under pytest-xdist's
    # ``--dist loadgroup`` (scripts/test.sh) they run one after the other on one
    # worker, as they would alone, while the other workers take the rest.
    for item in items:
        if 'integration' in item.keywords:
            item.add_marker(pytest.mark.xdist_group('dds'))
    if HAVE_RCLPY or os.environ.get('CONSENSUS_REQUIRE_ROS') == '1':
        return
    skip = pytest.mark.skip(reason='rclpy is not importable (run scripts/bootstrap.sh)')
    for item in items:
        if 'ros' in item.keywords or 'integration' in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope='session')
def repo_root():
    """Return the repository root (the package source directory)."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def lint_paths():
    """
    Return the repository's top-level Python files and folders, relative.

    The set ament_flake8 and ament_pep257 would walk from the package root
    (hidden and underscore folders excluded), less the folders in NOT_LINTED.
    """
    paths = []
    for entry in sorted(REPO_ROOT.iterdir()):
        if entry.name in NOT_LINTED or entry.name[0] in '._':
            continue
        if entry.is_file() and entry.suffix == '.py':
            paths.append(entry.name)
        elif entry.is_dir() and next(entry.rglob('*.py'), None) is not None:
            paths.append(entry.name)
    return paths


@pytest.fixture
def ros_context():
    """
    Yield an initialised private rclpy Context, shut down afterwards.

    Pass it on as ``context=`` to nodes and executors; the default context
    stays untouched.
    """
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
