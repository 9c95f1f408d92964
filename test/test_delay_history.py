"""Tests of the zero-order-hold delay histories and the consensus input."""

import math

from consensus_agent.consensus import consensus_input, DelayedHistory, STAMP_TOLERANCE
from hypothesis import given, settings, strategies as st
import pytest

T = 0.2


def _filled(stamps, max_age=100.0):
    history = DelayedHistory(max_age)
    for stamp in stamps:
        history.add(stamp, f'v{stamp}')
    return history


# -- zero-order hold ------------------------------------------------------------

def test_empty_history():
    history = DelayedHistory(1.0)
    assert len(history) == 0
    assert history.newest_stamp is None
    assert history.sample_at(0.0) is None
    assert history.sample_at(1e9) is None


def test_sample_at_is_zero_order_hold():
    history = _filled([1.0, 2.0, 3.0])
    assert history.sample_at(0.999) is None                 # before the first sample
    assert history.sample_at(1.0) == (1.0, 'v1.0')
    assert history.sample_at(1.5) == (1.0, 'v1.0')
    assert history.sample_at(2.0 - 1e-3) == (1.0, 'v1.0')
    assert history.sample_at(2.0) == (2.0, 'v2.0')
    assert history.sample_at(2.999) == (2.0, 'v2.0')
    assert history.sample_at(3.0) == (3.0, 'v3.0')
    assert history.sample_at(50.0) == (3.0, 'v3.0')          # held after the last
    assert history.newest_stamp == 3.0


def test_sample_at_stamp_tolerance():
    """Sim stamps are k * T: 3 * 0.2 is 0.6000000000000001, a lookup at 0.6 still sees it."""
    history = DelayedHistory(10.0)
    for k in range(6):
        history.add(k * T, k)
    assert 3 * T != 0.6
    assert history.sample_at(0.6) == (3 * T, 3)
    assert history.sample_at(0.6 - 0.5 * STAMP_TOLERANCE)[1] == 3
    assert history.sample_at(0.6 - 2.0 * STAMP_TOLERANCE)[1] == 2
    assert history.sample_at(-0.5 * STAMP_TOLERANCE) == (0.0, 0)
    assert history.sample_at(-2.0 * STAMP_TOLERANCE) is None


def test_delayed_lookup_like_the_agents():
    """A delay of 0.6 s at 5 Hz reads the sample three steps back."""
    history = DelayedHistory(2.0)
    for k in range(20):
        history.add(k * T, (float(k), 0.0))
        if k >= 3:
            assert history.sample_at(k * T - 0.6)[1] == (float(k - 3), 0.0)
        # A delay between samples holds the older one.
        if k >= 2:
            assert history.sample_at(k * T - 0.3)[1] == (float(k - 2), 0.0)


def test_out_of_order_insert():
    history = _filled([1.0, 3.0])
    history.add(2.0, 'late')
    assert len(history) == 3
    assert history.sample_at(2.5) == (2.0, 'late')
    assert history.sample_at(3.0) == (3.0, 'v3.0')
    history.add(0.5, 'older')
    assert history.sample_at(0.7) == (0.5, 'older')
    assert history.sample_at(0.4) is None
    assert history.newest_stamp == 3.0


def test_same_stamp_replaces():
    history = _filled([1.0, 2.0, 3.0])
    history.add(2.0, 'new')
    assert len(history) == 3
    assert history.sample_at(2.5) == (2.0, 'new')
    history.add(3.0, 'newest')
    assert len(history) == 3
    assert history.sample_at(3.0) == (3.0, 'newest')


@pytest.mark.parametrize('offset', [0.5 * STAMP_TOLERANCE, -0.5 * STAMP_TOLERANCE])
@pytest.mark.parametrize('middle', [True, False])
def test_stamp_within_tolerance_replaces(offset, middle):
    """Stamps closer than STAMP_TOLERANCE count as equal, above or below, newest or not."""
    history = _filled([1.0, 2.0] if middle else [1.0])
    history.add(1.0 + offset, 'again')
    assert len(history) == (2 if middle else 1)
    assert history.sample_at(1.0)[1] == 'again'
    assert history.sample_at(1.0 + offset)[1] == 'again'


def test_pruning_keeps_the_sample_behind_the_cutoff():
    history = DelayedHistory(1.0)
    stamps = [0.0, 0.3, 0.6, 0.9, 1.2, 1.5]
    for stamp in stamps:
        history.add(stamp, stamp)
    # Cutoff 1.5 - 1.0 = 0.5: 0.3 stays for the hold, 0.0 goes.
    assert len(history) == 5
    assert history.sample_at(0.5) == (0.3, 0.3)
    assert history.sample_at(1.5 - 1.0) == (0.3, 0.3)
    assert history.sample_at(0.2) is None


def test_pruning_on_aligned_stamps():
    history = DelayedHistory(1.0)
    for k in range(11):
        history.add(k * T, k)
    # Newest 2.0, cutoff 1.0: the sample at 1.0 is kept, older ones dropped.
    assert len(history) == 6
    assert history.sample_at(2.0 - 1.0) == (5 * T, 5)
    assert history.sample_at(0.9) is None


@settings(max_examples=100, deadline=None)
@given(gaps=st.lists(st.floats(min_value=0.01, max_value=2.0), min_size=1, max_size=40),
       max_age=st.floats(min_value=0.05, max_value=5.0))
def test_pruning_lookup_at_max_age_always_answers(gaps, max_age):
    history = DelayedHistory(max_age)
    stamp = 0.0
    kept = []
    for gap in gaps:
        stamp += gap
        history.add(stamp, stamp)
        kept.append(stamp)
        newest = history.newest_stamp
        lookup = newest - max_age
        expected = [s for s in kept if s <= lookup + STAMP_TOLERANCE]
        got = history.sample_at(lookup)
        if expected:
            assert got == (expected[-1], expected[-1])
        else:
            assert got is None
        # Memory stays bounded: at most one sample at or behind the cutoff.
        newer = sum(1 for s in kept if s > lookup)
        assert len(history) == newer + (1 if newer < len(kept) else 0)


def test_clear():
    history = _filled([1.0, 2.0])
    history.clear()
    assert len(history) == 0
    assert history.newest_stamp is None
    assert history.sample_at(5.0) is None
    history.add(0.5, 'after')               # a clock jump back is fine after clear
    assert history.sample_at(0.5) == (0.5, 'after')


@pytest.mark.parametrize('max_age', [0.0, -1.0, math.nan, -math.inf])
def test_invalid_max_age(max_age):
    with pytest.raises(ValueError):
        DelayedHistory(max_age)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=50), min_size=1, max_size=30),
       st.floats(min_value=-1.0, max_value=12.0))
def test_sample_at_matches_brute_force(ticks, t):
    """Any insertion order: the hold returns the last value added at the newest stamp <= t."""
    history = DelayedHistory(1e6)
    latest = {}
    for n, k in enumerate(ticks):
        history.add(k * T, n)
        latest[k] = n
    candidates = [k for k in latest if k * T <= t + STAMP_TOLERANCE]
    got = history.sample_at(t)
    if not candidates:
        assert got is None
    else:
        k = max(candidates)
        assert got == (pytest.approx(k * T), latest[k])
    assert len(history) == len(latest)


# -- consensus input ------------------------------------------------------------

def test_consensus_input_hand_computed():
    own = (1.0, 2.0)
    neighbours = [(3.0, 4.0), (5.0, -2.0), (-1.0, 0.0)]
    # Mean (7/3, 2/3) minus own.
    ux, uy = consensus_input(own, neighbours)
    assert ux == pytest.approx(7.0 / 3.0 - 1.0)
    assert uy == pytest.approx(2.0 / 3.0 - 2.0)


def test_consensus_input_single_neighbour_is_offset():
    assert consensus_input((10.0, -5.0), [(13.0, -1.0)]) == pytest.approx((3.0, 4.0))
    assert math.hypot(*consensus_input((10.0, -5.0), [(13.0, -1.0)])) == pytest.approx(5.0)


def test_consensus_input_empty():
    assert consensus_input((4.0, 5.0), []) == (0.0, 0.0)
    assert consensus_input((4.0, 5.0), ()) == (0.0, 0.0)


def test_consensus_input_accepts_tuples_lists_and_ints():
    ux, uy = consensus_input([0, 0], ((2, 0), [0, 2]))
    assert (ux, uy) == (1.0, 1.0)
    assert isinstance(ux, float) and isinstance(uy, float)


def test_consensus_input_at_the_centre_is_zero():
    ux, uy = consensus_input((0.0, 0.0), [(1.0, 1.0), (-1.0, -1.0), (2.0, -3.0), (-2.0, 3.0)])
    assert ux == pytest.approx(0.0, abs=1e-15) and uy == pytest.approx(0.0, abs=1e-15)
