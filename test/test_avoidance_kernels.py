"""
The compiled avoidance tests equal the numpy ones, result for result.

:func:`consensus_agent.avoidance.avoid` and
:func:`consensus_agent.avoidance.rear_blocked` run on thousands of random
scans (readings near and far, invalid ones, both fields of view), goal turns
and every option, once with ``CONSENSUS_KERNELS=numpy`` and once compiled;
the results must be the same to the bit.  Whole runs are compared in
``test_kernels.py``.  Skips without numba unless ``CONSENSUS_REQUIRE_NUMBA=1``.
"""

from dataclasses import replace
import math
import os

from consensus_agent import avoidance_kernels
from consensus_agent.avoidance import (avoid, rear_blocked, RULE_CORRIDOR, RULE_FRONT,
                                       RULE_HALT, RULE_NONE, RULE_SIDE)
from consensus_agent.compiled import compiled_available, ENV
from consensus_agent.laser import beam_angles
from consensus_agent.scenario import AvoidanceParams
import numpy as np
import pytest

if not compiled_available():
    if os.environ.get('CONSENSUS_REQUIRE_NUMBA') == '1':
        raise RuntimeError('CONSENSUS_REQUIRE_NUMBA=1 but numba does not import')
    pytest.skip('numba is not installed (the "fast" extra)', allow_module_level=True)

OPTIONS = {
    'paper': AvoidanceParams(),
    'clearance': replace(AvoidanceParams(), clearance=2.0, halt_distance=5.5),
    'other_way': replace(AvoidanceParams(), other_way=True),
    'turn_guard': replace(AvoidanceParams(), turn_guard=True),
    'commit_turn': replace(AvoidanceParams(), commit_turn=True),
}


def _scan(rng, beams, fov):
    """Return (ranges, angles): some near, some far, some invalid."""
    angles = beam_angles(beams, fov)
    kind = rng.integers(0, 5)
    if kind == 0:                       # open space, one thing somewhere
        ranges = np.full(beams, np.inf)
        k = rng.integers(0, beams)
        width = rng.integers(1, 12)
        ranges[max(0, k - width):k + width] = rng.uniform(2.0, 200.0)
    elif kind == 1:                     # clutter at every distance
        ranges = rng.uniform(0.0, 60.0, beams)
    elif kind == 2:                     # a wall ahead at some angle
        d = rng.uniform(3.0, 160.0)
        with np.errstate(divide='ignore'):
            ranges = np.abs(d / np.cos(angles - rng.uniform(-0.5, 0.5)))
    elif kind == 3:                     # near contact, sideways
        ranges = rng.uniform(4.0, 12.0, beams)
    else:                               # something beside the robot only (rule 4)
        ranges = np.full(beams, np.inf)
        beside = (np.abs(angles) >= math.radians(61.0)) & (np.abs(angles) <= math.radians(90.0))
        beside &= np.sign(angles) == rng.choice([-1.0, 1.0])
        ranges[beside] = rng.uniform(5.0, 8.0, beside.sum())
    invalid = rng.random(beams) < 0.05
    ranges[invalid] = rng.choice([np.nan, -1.0, 0.0, 1e9], invalid.sum())
    return ranges, angles


def _both(monkeypatch, *args, **kwargs):
    monkeypatch.setenv(ENV, 'numpy')
    plain = avoid(*args, **kwargs)
    monkeypatch.setenv(ENV, 'numba')
    fast = avoid(*args, **kwargs)
    return plain, fast


@pytest.mark.parametrize('option', sorted(OPTIONS))
def test_avoid_compiled_equals_numpy_on_random_scans(option, monkeypatch):
    params = OPTIONS[option]
    rng = np.random.default_rng(sorted(OPTIONS).index(option))
    rules = set()
    for case in range(1500):
        beams, fov = ((181, math.pi), (360, 2.0 * math.pi), (37, math.radians(240)))[case % 3]
        ranges, angles = _scan(rng, beams, fov)
        goal = float(rng.choice([0.0, rng.uniform(-0.6, 0.6), math.radians(30.0)]))
        error = float(rng.uniform(-math.pi, math.pi))
        stopping = float(rng.choice([0.0, rng.uniform(0.0, 4.0)]))
        side = int(rng.integers(-1, 2))
        args = (ranges, angles, goal, params, 0.5, 150.0, stopping, stopping / 4.0, error, side)
        plain, fast = _both(monkeypatch, *args)
        assert fast == plain, (case, plain, fast)
        rules.add(plain.rule)
    # Every rule was exercised, so the comparison covered every branch.
    assert rules == {RULE_NONE, RULE_HALT, RULE_FRONT, RULE_CORRIDOR, RULE_SIDE}


def test_rear_blocked_compiled_equals_numpy(monkeypatch):
    rng = np.random.default_rng(5)
    seen = set()
    for case in range(1500):
        ranges, angles = _scan(rng, 181, math.pi)
        stopping = float(rng.uniform(0.0, 4.0))
        monkeypatch.setenv(ENV, 'numpy')
        plain = rear_blocked(ranges, angles, OPTIONS['clearance'], 0.5, 150.0, stopping, 1.0)
        monkeypatch.setenv(ENV, 'numba')
        fast = rear_blocked(ranges, angles, OPTIONS['clearance'], 0.5, 150.0, stopping, 1.0)
        assert fast is plain, case
        seen.add(plain)
    assert seen == {True, False}


def test_the_compiled_path_reports_bad_input_as_the_numpy_one(monkeypatch):
    monkeypatch.setenv(ENV, 'numba')
    with pytest.raises(ValueError, match='ranges and angles differ in shape'):
        avoid(np.ones(5), np.zeros(4), 0.0, AvoidanceParams())
    empty = avoid(np.zeros(0), np.zeros(0), 0.7, AvoidanceParams())
    assert empty.rule == RULE_NONE and empty.turn == AvoidanceParams().max_turn


def test_halt_scan_reports_the_nearest_reading_in_reach_and_its_angles():
    angles = np.radians([-100.0, -60.0, 0.0, 45.0, 89.0])
    ranges = np.array([1.0, 4.0, 4.0, np.nan, 3.0])
    r, nearest, a_max, a_min, view = avoidance_kernels.halt_scan(
        ranges, angles, 0.0, 300.0, 5.0, 0.0, 0.0, 0.0, math.radians(90.0))
    assert np.isinf(r[3]) and r[0] == 1.0           # NaN is invalid; -100 deg is out of view
    assert nearest == 4                             # 3.0 at 89 deg; -100 deg not in +-90
    assert a_max == pytest.approx(math.radians(89.0))
    assert a_min == pytest.approx(math.radians(-60.0))
    assert view == (angles[0], angles[-1])
