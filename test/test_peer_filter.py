"""Checks on peers' broadcasts before they reach the core."""

import math

from consensus_agent.peer_filter import PeerFilter, PeerFilterParams, REASONS
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

UNIT = (0.0, 0.0, 0.0, 1.0)


def make(**kwargs):
    return PeerFilter(PeerFilterParams(v_max=10.0, **kwargs))


def test_a_plausible_sample_is_accepted():
    f = make()
    assert f.check(2, 10.0, 100.0, 200.0, UNIT, 'map', now=10.05) is None
    assert f.accepted == 1 and sum(f.rejected.values()) == 0


@pytest.mark.parametrize('stamp, x, y, q, frame, reason', [
    (10.0, math.nan, 0.0, UNIT, 'map', 'not_finite'),
    (10.0, 0.0, math.inf, UNIT, 'map', 'not_finite'),
    (10.0, -math.inf, 0.0, UNIT, 'map', 'not_finite'),
    (math.nan, 0.0, 0.0, UNIT, 'map', 'not_finite'),
    (10.0, 0.0, 0.0, (0.0, 0.0, math.nan, 1.0), 'map', 'not_finite'),
    (10.0, 1e300, 0.0, UNIT, 'map', 'too_large'),
    (10.0, 0.0, -1e300, UNIT, 'map', 'too_large'),
    (10.0, 0.0, 0.0, (0.0, 0.0, 0.5, 0.5), 'map', 'bad_quaternion'),
    (10.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), 'map', 'bad_quaternion'),
    (0.0, 0.0, 0.0, UNIT, 'map', 'zero_stamp'),
    (5.0, 0.0, 0.0, UNIT, 'map', 'stale'),
    (10.7, 0.0, 0.0, UNIT, 'map', 'future'),
    (10.0, 0.0, 0.0, UNIT, 'odom', 'wrong_frame'),
    (10.0, 0.0, 0.0, UNIT, '', 'wrong_frame'),
])
def test_each_kind_of_bad_sample_is_rejected_and_counted(stamp, x, y, q, frame, reason):
    f = make()
    assert f.check(3, stamp, x, y, q, frame, now=10.0) == reason
    assert f.rejected[reason] == 1
    assert sum(f.rejected.values()) == 1 and f.accepted == 0


def test_a_unit_quaternion_of_any_heading_is_accepted():
    f = make()
    half = 1.2 / 2.0
    assert f.check(1, 1.0, 0.0, 0.0, (0.0, 0.0, math.sin(half), math.cos(half)), 'map') is None


def test_jumps_beyond_top_speed_are_rejected():
    f = make(jump_tolerance=1.0)
    assert f.check(4, 1.0, 0.0, 0.0) is None
    # 0.2 s later: 10 * 0.2 + 1 = 3 units are plausible, 3.5 are not.
    assert f.check(4, 1.2, 2.9, 0.0) is None
    assert f.check(4, 1.4, 2.9 + 3.5, 0.0) == 'jump'
    # The rejected sample did not become the reference.
    assert f.check(4, 1.4, 2.9 + 2.5, 0.0) is None
    # A long silence allows a long way.
    assert f.check(4, 31.4, 250.0, 0.0) is None


def test_jump_reference_is_per_peer_and_can_be_forgotten():
    f = make(jump_tolerance=0.0)
    assert f.check(1, 1.0, 0.0, 0.0) is None
    assert f.check(2, 1.1, 500.0, 0.0) is None         # another peer: no reference
    assert f.check(1, 1.1, 500.0, 0.0) == 'jump'
    f.forget(1)
    assert f.check(1, 1.1, 500.0, 0.0) is None
    f.forget()
    assert f.check(2, 0.5, 0.0, 0.0) is None            # no reference: no order check


def test_older_samples_than_the_reference_are_rejected():
    f = make()
    assert f.check(1, 2.0, 0.0, 0.0) is None
    assert f.check(1, 1.8, 0.0, 0.0) == 'out_of_order'
    assert f.check(1, 2.0, 0.0, 0.0) is None           # a duplicate is harmless


def test_age_checks_need_a_clock():
    f = make()
    assert f.check(1, 1.0, 0.0, 0.0, now=None) is None
    assert f.check(1, 1.0, 0.0, 0.0, now=100.0) == 'stale'


def test_every_reason_has_a_counter():
    assert set(make().rejected) == set(REASONS)


@settings(max_examples=500, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True),
       st.floats(allow_nan=True), st.tuples(*[st.floats()] * 4), st.text(max_size=5),
       st.one_of(st.none(), st.floats()))
def test_no_input_raises(stamp, x, y, q, frame, now):
    f = make()
    reason = f.check(1, stamp, x, y, q, frame, now)
    assert reason is None or reason in REASONS
    if reason is None:
        assert all(math.isfinite(v) for v in (stamp, x, y))
