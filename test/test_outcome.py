"""Tests of judging a run: true radii, lasting consensus and the tallies."""

import math

from consensus_agent import compiled
from consensus_agent.scenario import Arena
from consensus_agent.scenario import ConsensusParams
from consensus_agent.scenario import MotionLimits
from consensus_agent.scenario import Robot
from consensus_agent.scenario import Scenario
from consensus_agent.scenario import Units
from consensus_sim.outcome import (
    consensus_flags, first_lasting, last_to_rest, path_lengths, true_radii)
from consensus_sim.recording import RunResult
import numpy as np
import pytest

CCR = 20.0
# Agent 0 hears 1 and 2, agent 1 hears 0, agent 2 hears 1 (directed).
ADJ = ((0, 1, 1), (1, 0, 0), (0, 1, 0))


def _scenario(adjacency=ADJ):
    n = len(adjacency)
    return Scenario(
        name='synthetic',
        source='test',
        units=Units(length='px', metres_per_unit=0.001, step_s=0.2),
        arena=Arena(width=400.0, height=300.0, x_min=10.0, x_max=390.0,
                    y_min=12.0, y_max=288.0),
        robots=tuple(Robot(id=i + 1, x=50.0 * (i + 1), y=50.0, heading=0.0)
                     for i in range(n)),
        robot_radius=5.0,
        adjacency=tuple(tuple(row) for row in adjacency),
        link_delay_s=tuple(tuple(0.0 for _ in range(n)) for _ in range(n)),
        zones=(),
        obstacles=(),
        motion=MotionLimits(v_max=10.0, v_min=-10.0, accel=2.5, decel=12.5,
                            omega_max=1.0),
        consensus=ConsensusParams(ccr=CCR, step_min=10, step_max=100, b1=5, b2=10,
                                  phi_b=math.radians(45.0)),
    )


def _states(xy, v=None, omega=None):
    """Return (K+1, n, 5) states from (K+1, n, 2) positions and optional speeds."""
    xy = np.asarray(xy, dtype=float)
    states = np.zeros(xy.shape[:2] + (5,))
    states[..., 0:2] = xy
    if v is not None:
        states[..., 3] = v
    if omega is not None:
        states[..., 4] = omega
    return states


def _result(states, adjacency=ADJ):
    k = len(states)
    n = states.shape[1]
    return RunResult(scenario=_scenario(adjacency), behaviour='backtracking', seed=0,
                     t=np.arange(k) * 0.2, states=states,
                     modes=np.zeros((k, n), dtype=int), mode_names=('WAIT',),
                     heard=np.zeros((k, n), dtype=int), outcome=None)


# -- true_radii ---------------------------------------------------------------

def test_true_radii_hand_made():
    xy = [[(0.0, 0.0), (6.0, 0.0), (0.0, 3.0)],
          [(1.0, 1.0), (1.0, 1.0), (4.0, 5.0)]]
    r = true_radii(_states(xy), ADJ)
    assert r.shape == (2, 3)
    # Step 0: agent 0 -> mean of 1, 2 = (3, 1.5); agent 1 -> agent 0; agent 2 -> agent 1.
    np.testing.assert_allclose(r[0], [math.hypot(3.0, 1.5), 6.0, math.hypot(6.0, -3.0)])
    # Step 1: mean of (1, 1) and (4, 5) is (2.5, 3).
    np.testing.assert_allclose(r[1], [math.hypot(1.5, 2.0), 0.0, 5.0])


def test_true_radii_ignores_velocities_and_uses_all_neighbours():
    xy = [[(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)]]
    full = ((0, 1, 1), (1, 0, 1), (1, 1, 0))
    r_still = true_radii(_states(xy), full)
    r_moving = true_radii(_states(xy, v=3.0, omega=0.2), full)
    np.testing.assert_array_equal(r_still, r_moving)
    # Centres (5, 5), (0, 5), (5, 0).
    np.testing.assert_allclose(r_still[0], [math.hypot(5.0, 5.0), math.hypot(10.0, 5.0),
                                            math.hypot(5.0, 10.0)])


def test_true_radii_zero_at_common_point():
    xy = np.full((3, 3, 2), 7.0)
    np.testing.assert_array_equal(true_radii(_states(xy), ADJ), 0.0)


@pytest.mark.parametrize('n, density', [(3, 1.0), (6, 0.5), (40, 0.1), (200, 0.02)])
def test_true_radii_equals_the_dense_sum(n, density):
    rng = np.random.default_rng(n)
    a = (rng.random((n, n)) < density).astype(float)
    np.fill_diagonal(a, 0.0)
    for i in range(n):                              # every row hears someone
        if not a[i].any():
            a[i, (i + 1) % n] = 1.0
    xy = rng.uniform(-500.0, 500.0, size=(5, n, 2))
    states = _states(xy)
    dense = np.einsum('ij,kjd->kid', a, states[..., 0:2]) / a.sum(axis=1)[None, :, None]
    expected = np.hypot(*np.moveaxis(dense - states[..., 0:2], -1, 0))
    np.testing.assert_allclose(true_radii(states, a), expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize('n, density', [(6, 0.5), (30, 0.9), (120, 0.05)])
def test_true_radii_compiled_equals_numpy_to_the_bit(n, density, monkeypatch):
    # Weighted rows of up to 29 neighbours (numpy's pairwise sums start past 8
    # terms: the order of the additions shows), positions of mixed sizes.
    pytest.importorskip('numba')
    rng = np.random.default_rng(n)
    a = (rng.random((n, n)) < density) * rng.choice([1.0, 0.5, 3.0], size=(n, n))
    np.fill_diagonal(a, 0.0)
    for i in range(n):
        if not a[i].any():
            a[i, (i + 1) % n] = 1.0
    xy = rng.uniform(-500.0, 500.0, size=(7, n, 2)) * rng.choice([1e-3, 1.0, 1e3], (7, n, 1))
    states = _states(xy)
    monkeypatch.setenv(compiled.ENV, 'numpy')
    plain = true_radii(states, a)
    monkeypatch.setenv(compiled.ENV, 'numba')
    fast = true_radii(states, a)
    assert fast.shape == (7, n) and np.all(np.isfinite(fast))
    np.testing.assert_array_equal(fast, plain)


# -- first_lasting ------------------------------------------------------------

@pytest.mark.parametrize('flags, expected', [
    ([False, True, False, True, True], 3),
    ([False, False, False], None),
    ([True, True, True], 0),
    ([True, True, False], None),
    ([False, True], 1),
    ([True], 0),
    ([False], None),
    ([], None),
])
def test_first_lasting(flags, expected):
    assert first_lasting(np.array(flags, dtype=bool)) == expected


# -- consensus_flags ----------------------------------------------------------

def _clustered(k=6):
    """Three agents 2 apart, well inside ccr of each other, for ``k`` rows."""
    return np.tile(np.array([[(100.0, 100.0), (102.0, 100.0), (100.0, 102.0)]]), (k, 1, 1))


def test_consensus_flags_need_rest_and_ccr():
    states = _states(_clustered())
    flags = consensus_flags(_result(states))
    assert flags.dtype == bool and flags.shape == (6,)
    assert not flags[0]                             # the start never counts
    assert flags[1:].all()
    assert first_lasting(flags) == 1


def test_consensus_flags_require_v_zero():
    states = _states(_clustered())
    states[3, 1, 3] = 0.01
    flags = consensus_flags(_result(states))
    np.testing.assert_array_equal(flags, [False, True, True, False, True, True])
    states[5, 0, 3] = -0.01                         # reversing is motion too
    assert not consensus_flags(_result(states))[5]


def test_consensus_flags_require_omega_zero():
    states = _states(_clustered())
    states[2, 2, 4] = 0.1                           # turning on the spot
    flags = consensus_flags(_result(states))
    np.testing.assert_array_equal(flags, [False, True, False, True, True, True])
    assert first_lasting(flags) == 3


def test_consensus_flags_require_radius_within_ccr():
    xy = _clustered()
    xy[4:, 2] = (100.0, 100.0 + 2.0 * CCR + 1.0)     # agent 2 drifts away and stays
    flags = consensus_flags(_result(_states(xy)))
    np.testing.assert_array_equal(flags, [False, True, True, True, False, False])
    assert first_lasting(flags) is None


def test_consensus_flags_ccr_boundary_inclusive():
    # Agents 0 and 1 are exactly ccr from the centre of their neighbours.
    xy = np.array([[(0.0, 0.0), (CCR, 0.0), (CCR, 0.0)]] * 3)
    adjacency = ((0, 1, 1), (1, 0, 0), (0, 1, 0))
    r = true_radii(_states(xy), adjacency)
    assert r[1, 1] == CCR
    assert consensus_flags(_result(_states(xy), adjacency))[1:].all()


# -- path_lengths and last_to_rest --------------------------------------------

def test_path_lengths():
    xy = [[(0.0, 0.0), (5.0, 5.0), (1.0, 1.0)],
          [(3.0, 4.0), (5.0, 5.0), (1.0, 2.0)],
          [(3.0, 0.0), (5.0, 5.0), (1.0, 1.0)]]
    np.testing.assert_allclose(path_lengths(_states(xy)), [5.0 + 4.0, 0.0, 2.0])


def test_path_lengths_back_and_forth_is_not_net_displacement():
    xy = [[(0.0, 0.0)], [(10.0, 0.0)], [(0.0, 0.0)]]
    np.testing.assert_allclose(path_lengths(_states(xy)), [20.0])


def test_path_lengths_single_row():
    assert path_lengths(_states(np.zeros((1, 2, 2)))).tolist() == [0.0, 0.0]


def test_last_to_rest():
    states = _states(np.zeros((6, 3, 2)))
    states[0:2, 0, 3] = 1.0                 # agent 0 moves until step 1
    states[0:4, 1, 3] = 1.0                 # agent 1 until step 3
    assert last_to_rest(states) == 1        # agent 2 never moves
    states[4, 2, 4] = 0.3                   # agent 2 turns at step 4
    assert last_to_rest(states) == 2
    states[5, 0, 3] = -0.5                  # agent 0 reverses in the last step
    assert last_to_rest(states) == 0


def test_last_to_rest_moving_agent_beats_still_ones():
    states = _states(np.zeros((4, 3, 2)))
    states[0, 2, 3] = 1.0
    assert last_to_rest(states) == 2
