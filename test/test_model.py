"""Tests of the fifth-order unicycle model against closed forms and RK4."""

import math

from consensus_agent.model import clip, limit_command, step, UnicycleState
from consensus_agent.scenario import MotionLimits
from hypothesis import given, settings, strategies as st
import pytest

T = 0.2
SERIES_LIMIT = 1e-3     # |omega T| below which the model uses its series branch


def _rk4(state, u1, omega, period, substeps=2000):
    """
    Integrate x' = v cos phi, y' = v sin phi, phi' = omega, v' = u1 by RK4.

    ``u1`` constant and ``omega`` held over the whole period, as the model
    assumes; returns (x, y, phi, v) with phi not wrapped.
    """
    def f(s):
        _, _, phi, v = s
        return (v * math.cos(phi), v * math.sin(phi), omega, u1)

    s = (state.x, state.y, state.phi, state.v)
    h = period / substeps
    for _ in range(substeps):
        k1 = f(s)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(s, k1)))
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(s, k2)))
        k4 = f(tuple(a + h * b for a, b in zip(s, k3)))
        s = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
    return s


def _same_angle(a, b, tol=1e-12):
    return abs(math.remainder(a - b, 2.0 * math.pi)) < tol


# -- closed forms ---------------------------------------------------------------

@pytest.mark.parametrize('phi', [0.0, 0.7, math.pi / 2.0, -2.5, math.pi - 1e-3])
@pytest.mark.parametrize('v', [1.0, 2.0, -1.5])
def test_straight_line_constant_speed(phi, v):
    state = UnicycleState(10.0, -4.0, phi, v, 0.0)
    for k in range(1, 51):
        state = step(state, v, 0.0, T)
        assert state.x == pytest.approx(10.0 + v * k * T * math.cos(phi), abs=1e-10)
        assert state.y == pytest.approx(-4.0 + v * k * T * math.sin(phi), abs=1e-10)
        assert _same_angle(state.phi, phi)
        assert state.v == v and state.omega == 0.0


@pytest.mark.parametrize('v, omega, phi0', [
    (2.0, 0.5, 0.3),
    (1.0, -1.2, 2.0),
    (-1.5, 0.8, -1.0),
    (3.0, 5.0, 0.0),        # large omega T = 1
])
def test_circular_arc_constant_speed(v, omega, phi0):
    x0, y0 = 100.0, 50.0
    radius = v / omega
    cx, cy = x0 - radius * math.sin(phi0), y0 + radius * math.cos(phi0)
    state = UnicycleState(x0, y0, phi0, v, omega)
    for k in range(1, 201):
        state = step(state, v, omega, T)
        phi = phi0 + omega * k * T
        tol = 1e-12 * k + 1e-11
        assert state.x == pytest.approx(cx + radius * math.sin(phi), abs=tol)
        assert state.y == pytest.approx(cy - radius * math.cos(phi), abs=tol)
        assert math.hypot(state.x - cx, state.y - cy) == pytest.approx(abs(radius), abs=tol)
        assert _same_angle(state.phi, phi, 1e-10)
        if k == 1:
            # One step along the arc: chord 2 R sin(omega T / 2).
            chord = math.hypot(state.x - x0, state.y - y0)
            assert chord == pytest.approx(abs(2.0 * radius * math.sin(omega * T / 2.0)),
                                          rel=1e-12)


@pytest.mark.parametrize('u1, v0, phi', [
    (0.5, 0.0, 0.0),
    (2.5, 1.0, 1.0),
    (-0.5, 2.0, -2.0),      # braking, still moving forward
    (-2.0, 0.0, 3.0),       # accelerating backwards
])
def test_constant_acceleration_straight(u1, v0, phi):
    state = UnicycleState(0.0, 0.0, phi, v0, 0.0)
    for k in range(1, 21):
        state = step(state, v0 + u1 * k * T, 0.0, T)
        t = k * T
        s = v0 * t + u1 * t * t / 2.0
        assert state.x == pytest.approx(s * math.cos(phi), abs=1e-11)
        assert state.y == pytest.approx(s * math.sin(phi), abs=1e-11)
        assert state.v == pytest.approx(v0 + u1 * t, abs=1e-12)


def test_single_step_constant_acceleration():
    state = step(UnicycleState(1.0, 2.0, 0.0, 1.0, 0.0), 1.5, 0.0, T)
    # u1 = 2.5, so x += 1 * 0.2 + 2.5 * 0.04 / 2.
    assert state.x == pytest.approx(1.0 + 0.2 + 0.05, abs=1e-14)
    assert state.y == pytest.approx(2.0, abs=1e-14)
    assert state.v == 1.5


# -- against RK4 ----------------------------------------------------------------

@pytest.mark.parametrize('v0, v1, omega, phi0', [
    (0.0, 2.0, 0.7, 0.0),
    (2.0, 1.5, -0.9, 1.3),
    (-1.0, 0.5, 2.4, -3.0),
    (1.0, -1.0, 5.0, 2.0),
    (3.0, 3.5, -12.0, 0.5),
])
def test_general_step_vs_rk4(v0, v1, omega, phi0):
    state = UnicycleState(5.0, -7.0, phi0, v0, 0.3)
    u1 = (v1 - v0) / T
    got = step(state, v1, omega, T)
    x, y, phi, v = _rk4(state, u1, omega, T)
    assert abs(got.x - x) < 1e-9
    assert abs(got.y - y) < 1e-9
    assert _same_angle(got.phi, phi, 1e-12)
    assert got.v == v1
    assert got.omega == omega


@settings(max_examples=40, deadline=None)
@given(v0=st.floats(-3.0, 3.0), v1=st.floats(-3.0, 3.0), omega=st.floats(-6.0, 6.0),
       phi0=st.floats(-math.pi, math.pi), period=st.floats(0.05, 0.5))
def test_step_vs_rk4_random(v0, v1, omega, phi0, period):
    state = UnicycleState(0.0, 0.0, phi0, v0, 0.0)
    got = step(state, v1, omega, period)
    x, y, _, _ = _rk4(state, (v1 - v0) / period, omega, period, substeps=400)
    assert abs(got.x - x) < 1e-9
    assert abs(got.y - y) < 1e-9


def _displacement(state, v1, omega):
    nxt = step(state, v1, omega, T)
    return nxt.x - state.x, nxt.y - state.y


@pytest.mark.parametrize('v0, v1, phi0', [
    (1.0, 1.5, 0.4),
    (2.0, 0.0, -2.2),
    (0.0, 2.0, 1.5707),
    (-1.0, -0.2, 3.0),
    (1.0, -1.0, 0.5),       # reversing: the net displacement nearly cancels
])
def test_small_omega_series_continuity(v0, v1, phi0):
    """The series branch (|omega T| < 1e-3) meets the exact branch at the threshold."""
    state = UnicycleState(0.0, 0.0, phi0, v0, 0.0)
    for sign in (1.0, -1.0):
        below = sign * math.nextafter(SERIES_LIMIT, 0.0) / T
        above = sign * math.nextafter(SERIES_LIMIT, 1.0) / T
        assert abs(below * T) < SERIES_LIMIT <= abs(above * T)
        dx_b, dy_b = _displacement(state, v1, below)
        dx_a, dy_a = _displacement(state, v1, above)
        # Relative to the distance travelled (the net displacement may cancel).
        scale = max(math.hypot(dx_a, dy_a), 0.5 * (abs(v0) + abs(v1)) * T)
        assert math.hypot(dx_b - dx_a, dy_b - dy_a) < 1e-10 * scale
        # Both agree with a fine RK4 on either side.
        for omega, (dx, dy) in ((below, (dx_b, dy_b)), (above, (dx_a, dy_a))):
            x, y, _, _ = _rk4(state, (v1 - v0) / T, omega, T, substeps=500)
            assert math.hypot(dx - x, dy - y) < 1e-10 * scale


@pytest.mark.parametrize('omega_t', [0.0, 1e-9, 1e-6, 1e-4, 5e-4, 9.99e-4, 1.001e-3, 2e-3])
def test_small_omega_vs_rk4(omega_t):
    state = UnicycleState(3.0, 4.0, 0.9, 1.2, 0.0)
    v1 = 1.7
    omega = omega_t / T
    dx, dy = _displacement(state, v1, omega)
    x, y, _, _ = _rk4(state, (v1 - state.v) / T, omega, T, substeps=500)
    scale = math.hypot(dx, dy)
    assert math.hypot(dx - (x - 3.0), dy - (y - 4.0)) < 1e-10 * scale


def test_heading_wrapped():
    state = UnicycleState(0.0, 0.0, 3.0, 1.0, 0.0)
    nxt = step(state, 1.0, 1.0, T)
    assert -math.pi <= nxt.phi < math.pi
    assert nxt.phi == pytest.approx(3.2 - 2.0 * math.pi, abs=1e-12)
    back = step(UnicycleState(0.0, 0.0, -3.0, 1.0, 0.0), 1.0, -1.0, T)
    assert back.phi == pytest.approx(-3.2 + 2.0 * math.pi, abs=1e-12)
    # Many turns never leave the range.
    s = state
    for _ in range(500):
        s = step(s, 1.0, 3.0, T)
        assert -math.pi <= s.phi < math.pi


def test_step_returns_new_state_and_keeps_old():
    state = UnicycleState(1.0, 1.0, 0.0)
    nxt = step(state, 0.5, 0.2, T)
    assert state.as_tuple() == (1.0, 1.0, 0.0, 0.0, 0.0)
    assert nxt.v == 0.5 and nxt.omega == 0.2
    assert len(nxt.as_tuple()) == 5


# -- limit_command --------------------------------------------------------------

LIMITS = MotionLimits(v_max=2.0, v_min=-1.5, accel=0.5, decel=2.5, omega_max=1.0)
DV = max(LIMITS.accel, LIMITS.decel) * T      # 0.5 per step


def _at(v, omega=0.0):
    return UnicycleState(0.0, 0.0, 0.0, v, omega)


def test_clip():
    assert clip(5.0, 0.0, 1.0) == 1.0
    assert clip(-5.0, 0.0, 1.0) == 0.0
    assert clip(0.5, 0.0, 1.0) == 0.5


@pytest.mark.parametrize('v, v_cmd, expected', [
    (0.0, 10.0, DV),            # rate limited up
    (0.0, -10.0, -DV),          # rate limited down
    (0.0, 0.3, 0.3),            # within reach
    (1.8, 10.0, 2.0),           # v_max
    (-1.3, -10.0, -1.5),        # v_min
    (2.0, 2.0, 2.0),
    (1.0, -1.0, 1.0 - DV),      # braking, same per-step bound
    (2.0, 0.0, 2.0 - DV),
])
def test_limit_command_speed(v, v_cmd, expected):
    v_new, _ = limit_command(_at(v), v_cmd, 0.0, LIMITS, T)
    assert v_new == pytest.approx(expected, abs=1e-12)


def test_limit_command_uses_larger_of_accel_and_decel():
    swapped = MotionLimits(v_max=2.0, v_min=-1.5, accel=2.5, decel=0.5, omega_max=1.0)
    assert limit_command(_at(0.0), 10.0, 0.0, swapped, T)[0] == pytest.approx(0.5)
    assert limit_command(_at(0.0), 10.0, 0.0, LIMITS, 0.1)[0] == pytest.approx(0.25)


def test_limit_command_state_beyond_limits_is_pulled_into_range():
    v_new, _ = limit_command(_at(5.0), 5.0, 0.0, LIMITS, T)
    assert v_new == LIMITS.v_max


@pytest.mark.parametrize('omega_cmd, expected', [
    (5.0, 1.0), (-5.0, -1.0), (0.3, 0.3), (-1.0, -1.0), (0.0, 0.0)])
def test_limit_command_turn_rate(omega_cmd, expected):
    assert limit_command(_at(0.0, 0.9), 0.0, omega_cmd, LIMITS, T)[1] == expected


@pytest.mark.parametrize('v_cmd, omega_cmd', [
    (math.nan, 0.5), (0.5, math.nan), (math.inf, 0.0), (0.0, -math.inf),
    (math.nan, math.nan)])
def test_limit_command_non_finite_stops(v_cmd, omega_cmd):
    assert limit_command(_at(0.0), v_cmd, omega_cmd, LIMITS, T) == (0.0, 0.0)
    # When moving, a non-finite command is a stop command, braking at the base's limit.
    moving = _at(1.0, 0.8)
    assert limit_command(moving, v_cmd, omega_cmd, LIMITS, T) == \
        limit_command(moving, 0.0, 0.0, LIMITS, T)
    v_new, omega_new = limit_command(moving, v_cmd, omega_cmd, LIMITS, T)
    assert v_new == pytest.approx(1.0 - DV) and omega_new == 0.0
    assert all(math.isfinite(c) for c in (v_new, omega_new))


@settings(max_examples=200, deadline=None)
@given(v=st.floats(-1.5, 2.0), v_cmd=st.floats(-1e3, 1e3), omega_cmd=st.floats(-1e3, 1e3))
def test_limit_command_invariants(v, v_cmd, omega_cmd):
    v_new, omega_new = limit_command(_at(v), v_cmd, omega_cmd, LIMITS, T)
    assert LIMITS.v_min <= v_new <= LIMITS.v_max
    assert abs(v_new - v) <= DV + 1e-12
    assert abs(omega_new) <= LIMITS.omega_max
    # The command itself is kept whenever it is reachable.
    if LIMITS.v_min <= v_cmd <= LIMITS.v_max and abs(v_cmd - v) <= DV - 1e-12:
        assert v_new == v_cmd
    if abs(omega_cmd) <= LIMITS.omega_max:
        assert omega_new == omega_cmd
