"""
The fifth-order unicycle model of paper section 2, stepped with period T.

State (x, y, phi, v, omega) with x' = v cos(phi), y' = v sin(phi),
phi' = omega, v' = u1, omega' = u2.  Over one step [kT, (k+1)T) the linear
acceleration u1 is constant (so v ramps from v_k to v_{k+1}) and the turn rate
is held at omega_{k+1}, set at the start of the step (u2 acts as an impulse at
the step boundary).  Under these inputs the position integral has the closed
form used in :func:`step`, so the discrete model is exact, not an Euler
approximation.
"""

from dataclasses import dataclass
import math

from consensus_agent.geometry import wrap_angle
from consensus_agent.scenario import MotionLimits


@dataclass(frozen=True)
class UnicycleState:
    """Pose and velocities of one robot, in scenario units and seconds."""

    x: float
    y: float
    phi: float
    v: float = 0.0
    omega: float = 0.0

    def as_tuple(self):
        """Return (x, y, phi, v, omega)."""
        return (self.x, self.y, self.phi, self.v, self.omega)


def clip(value: float, low: float, high: float) -> float:
    """Clamp ``value`` to [low, high]."""
    return low if value < low else high if value > high else value


def limit_command(state: UnicycleState, v_cmd: float, omega_cmd: float,
                  limits: MotionLimits, period: float):
    """
    Clamp a velocity command to what a base can do within one step.

    Speeds to [v_min, v_max], turn rate to +-omega_max and the change of speed
    to the larger of the acceleration and deceleration limits (a base's
    physical limit; the behaviours keep their own tighter a and d).
    Non-finite commands become a stop.
    """
    if not (math.isfinite(v_cmd) and math.isfinite(omega_cmd)):
        v_cmd, omega_cmd = 0.0, 0.0
    dv_max = max(limits.accel, limits.decel) * period
    v_new = clip(v_cmd, state.v - dv_max, state.v + dv_max)
    v_new = clip(v_new, limits.v_min, limits.v_max)
    omega_new = clip(omega_cmd, -limits.omega_max, limits.omega_max)
    return v_new, omega_new


def _displacement(v0: float, u1: float, omega: float, phi0: float, period: float):
    """Return (dx, dy) of the integral of (v0 + u1 t)(cos, sin)(phi0 + omega t)."""
    s = period
    if abs(omega * s) < 1e-3:
        # Second-order series in omega: avoids the cancellation of u1/omega^2.
        m0 = v0 * s + u1 * s * s / 2.0
        m1 = v0 * s * s / 2.0 + u1 * s ** 3 / 3.0
        m2 = v0 * s ** 3 / 3.0 + u1 * s ** 4 / 4.0
        c, n = math.cos(phi0), math.sin(phi0)
        w2 = omega * omega / 2.0
        dx = c * m0 - omega * n * m1 - w2 * c * m2
        dy = n * m0 + omega * c * m1 - w2 * n * m2
        return dx, dy
    phi1 = phi0 + omega * s
    v1 = v0 + u1 * s
    inv_w, inv_w2 = 1.0 / omega, 1.0 / (omega * omega)
    # cos(phi1) - cos(phi0) and sin(phi1) - sin(phi0) in half-angle form: the
    # plain differences lose about 1e-10 (relative) to cancellation near the
    # series threshold once multiplied by u1 / omega^2.
    mid, sin_half = phi0 + 0.5 * omega * s, math.sin(0.5 * omega * s)
    dx = (v1 * math.sin(phi1) - v0 * math.sin(phi0)) * inv_w \
        - 2.0 * u1 * math.sin(mid) * sin_half * inv_w2
    dy = (-v1 * math.cos(phi1) + v0 * math.cos(phi0)) * inv_w \
        + 2.0 * u1 * math.cos(mid) * sin_half * inv_w2
    return dx, dy


def step(state: UnicycleState, v_next: float, omega_next: float,
         period: float) -> UnicycleState:
    """
    Advance ``state`` by one period under a command already within limits.

    ``v_next`` is the speed reached at the end of the step (u1 = (v_next - v)/T)
    and ``omega_next`` the turn rate held over the step.
    """
    u1 = (v_next - state.v) / period
    dx, dy = _displacement(state.v, u1, omega_next, state.phi, period)
    return UnicycleState(state.x + dx, state.y + dy,
                         wrap_angle(state.phi + omega_next * period),
                         v_next, omega_next)
