"""The paper's kinematic controllers and the follower's gain law. Pure functions.

Frames (PAPER-NOTES): robot X forward, Y left, angles counter-clockwise positive. u is the
forward speed in m/s, r the yaw rate in rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Limits:
    """Saturation, each speed clipped on its own to +-its bound, so each keeps its sign."""

    u_max_mps: float
    r_max_radps: float

    def clip(self, u_mps: float, r_radps: float) -> tuple[float, float]:
        return (max(-self.u_max_mps, min(self.u_max_mps, u_mps)),
                max(-self.r_max_radps, min(self.r_max_radps, r_radps)))


def leader_law(d_m: float, alpha_rad: float, gain_k_per_s: float, offset_l_m: float,
               limits: Limits) -> tuple[float, float]:
    """Eq. (23): u = K (d cos a - L), r = K d sin a / L, saturated. Drives the heading point
    R_h, L ahead of the axle centre, onto the waypoint."""
    u = gain_k_per_s * (d_m * math.cos(alpha_rad) - offset_l_m)
    r = gain_k_per_s * d_m * math.sin(alpha_rad) / offset_l_m
    return limits.clip(u, r)


@dataclass(frozen=True)
class ArcLimits:
    """Beyond the paper: the leader drives forward on arcs (``leader_arc``)."""

    curvature_max_per_m: float
    turn_speed_mps: float
    curvature_rate_per_m2: float
    """0: the curvature may jump."""
    u_max_mps: float
    accel_max_mps2: float = 0.0
    """The forward speed rises by at most this per second (0: unbounded); it falls at once
    (stops stay immediate)."""


def leader_arc(u_mps: float, r_radps: float, curvature_per_m: float, limits: ArcLimits,
               dt_s: float, last_u_mps: float = 0.0) -> tuple[float, float, float]:
    """Eq. (23)'s (u, r) made an arc: returns (u, r, curvature). Not the paper's law.

    Where (23) asks for a turn tighter than ``curvature_max_per_m`` (at a waypoint it turns
    on the spot), the leader drives forward at least at ``turn_speed_mps`` on the tightest
    arc instead; it never reverses. The curvature moves from ``curvature_per_m`` (the last
    tick's) by at most ``curvature_rate_per_m2`` per metre driven, so the formation's
    headings turn with the distance the leader drives (``docs/control.md``). The speed rises
    from ``last_u_mps`` (the last tick's) by at most ``accel_max_mps2`` per second."""
    c_max = limits.curvature_max_per_m
    if u_mps <= 0.0 and r_radps == 0.0:
        return 0.0, 0.0, curvature_per_m
    if abs(r_radps) > c_max * max(u_mps, 0.0):
        u = min(limits.u_max_mps, max(u_mps, limits.turn_speed_mps))
        want = math.copysign(c_max, r_radps)
    else:
        u, want = u_mps, r_radps / u_mps
    if limits.accel_max_mps2 > 0.0:
        u = min(u, max(last_u_mps, 0.0) + limits.accel_max_mps2 * dt_s)
    if limits.curvature_rate_per_m2 > 0.0:
        step = limits.curvature_rate_per_m2 * u * dt_s
        want = max(curvature_per_m - step, min(curvature_per_m + step, want))
    return u, want * u, want


def leader_error_m(d_m: float, alpha_rad: float, offset_l_m: float) -> float:
    """Distance from R_h to the waypoint: |(e_X, e_Y)| of eq. (20)."""
    return math.hypot(d_m * math.cos(alpha_rad) - offset_l_m, d_m * math.sin(alpha_rad))


def follower_errors(z_m: float, theta_rad: float, z0_m: float,
                    theta0_rad: float) -> tuple[float, float]:
    """Eq. (2): e_X = z cos t - z0 cos t0, e_Y = z sin t - z0 sin t0 (camera frame)."""
    return (z_m * math.cos(theta_rad) - z0_m * math.cos(theta0_rad),
            z_m * math.sin(theta_rad) - z0_m * math.sin(theta0_rad))


def follower_law(z_m: float, theta_rad: float, z0_m: float, theta0_rad: float,
                 gain_k_per_s: float, offset_l_m: float, limits: Limits,
                 exact_linearising: bool = False,
                 target_velocity_mps: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """Eq. (17) with the smoothed z and theta: u = K e_X, r = K e_Y / L, saturated.

    ``exact_linearising`` keeps the rotation terms that eqs. (3)-(4) drop (PAPER-NOTES, gap 3):
    r = K e_Y / (L + q_x), u = K e_X + r q_y, with q = (z cos t, z sin t) the marker seen from
    the camera. Not the paper's law; stable for formation angles beyond +-56 deg too.

    ``target_velocity_mps`` = (TV_X, TV_Y), the leader's velocity in the follower's frame,
    is fed forward: eq. (6) solved with TV known instead of dropped (``docs/control.md``):
    u = TV_X + K e_X, r = (TV_Y + K e_Y) / L, or exactly r = (TV_Y + K e_Y) / (L + q_x),
    u = TV_X + K e_X + r q_y. Zero (the default) is eq. (17) as written. Not the paper's law.
    """
    e_x, e_y = follower_errors(z_m, theta_rad, z0_m, theta0_rad)
    tv_x, tv_y = target_velocity_mps
    if not exact_linearising:
        return limits.clip(tv_x + gain_k_per_s * e_x, (tv_y + gain_k_per_s * e_y) / offset_l_m)
    q_x, q_y = z_m * math.cos(theta_rad), z_m * math.sin(theta_rad)
    r = (tv_y + gain_k_per_s * e_y) / (offset_l_m + q_x)
    return limits.clip(tv_x + gain_k_per_s * e_x + r * q_y, r)


def delay_limited_gain_per_s(loop_delay_s: float, ratio: float = 1 / math.e) -> float:
    """The largest gain a loop with delay tau takes without overshoot: K = ratio / tau.

    For e' = -K e(t - tau) the characteristic equation s + K exp(-s tau) = 0 has a real
    double root at K tau = 1/e (no overshoot below it) and its stability edge at K tau = pi/2
    (``docs/control.md``). Not the paper's: eq. (19) raises K without such a bound."""
    return ratio / loop_delay_s


def sign(x: float) -> int:
    return (x > 0) - (x < 0)


@dataclass(frozen=True)
class GainTuning:
    """Eq. (19): K_n = K_{n-1} + Te beta sign(F - z0*), clamped to [k_min, k_max] (PAPER-NOTES:
    unclamped, K goes negative at leader stops and the target is lost)."""

    beta_per_s2: float
    z0_star_m: float
    k_min_per_s: float
    k_max_per_s: float

    def step(self, gain_k_per_s: float, forecast_z_m: float, dt_s: float) -> float:
        k = gain_k_per_s + dt_s * self.beta_per_s2 * sign(forecast_z_m - self.z0_star_m)
        return max(self.k_min_per_s, min(self.k_max_per_s, k))
