"""The early stop's test of a settled step (``batch.settled_step``), case by case. No ROS."""

from consensus_agent.behaviours import Mode
from consensus_sim.batch import HOLDING_MODES, settled_step
import numpy as np
import pytest

HALTED, WAIT, BRAKE = int(Mode.HALTED), int(Mode.WAIT), int(Mode.BRAKE)


def _rest(n=3):
    return np.zeros((n, 5))


@pytest.mark.parametrize('dtype', [np.int8, np.int64])
def test_at_rest_in_unchanged_holding_modes_is_settled(dtype):
    for mode in HOLDING_MODES:
        modes = np.array([int(mode), HALTED, WAIT], dtype=dtype)
        assert settled_step(_rest(), modes, modes.copy())


@pytest.mark.parametrize('column, value', [(3, 0.1), (4, -0.2), (3, np.nan), (4, np.inf)])
def test_any_speed_or_turn_rate_is_not_settled(column, value):
    states = _rest()
    states[1, column] = value
    modes = np.array([HALTED, HALTED, WAIT])
    assert not settled_step(states, modes, modes)


def test_a_signed_zero_speed_is_at_rest():
    states = _rest()
    states[:, 3] = -0.0
    modes = np.array([HALTED, WAIT, HALTED])
    assert settled_step(states, modes, modes)


def test_a_mode_that_changed_or_does_not_hold_is_not_settled():
    modes = np.array([HALTED, WAIT, HALTED])
    assert not settled_step(_rest(), modes, np.array([HALTED, HALTED, HALTED]))
    braking = np.array([HALTED, BRAKE, HALTED])
    assert not settled_step(_rest(), braking, braking)


@pytest.mark.parametrize('value', [-1, len(Mode), 99])
def test_a_value_that_is_no_mode_is_not_holding(value):
    modes = np.array([HALTED, value, HALTED])
    assert not settled_step(_rest(), modes, modes)


def test_no_robots_is_settled():
    empty = np.zeros(0, dtype=np.int8)
    assert settled_step(np.zeros((0, 5)), empty, empty)
