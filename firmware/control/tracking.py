"""The leader's marker followed in the follower's odometry frame, and the leader's velocity
from it or from the leader's broadcast. Pure; no clock (times are arguments).

Why the odometry frame (``docs/control.md``): in the follower's own frame the marker moves
by the leader's motion *and* by the follower's turning, and the DES lags both. Each sample
(z, theta) is put where odometry says the camera was when it was taken; there the marker
moves by the leader's motion alone, the DES (``TimedSmoother``) smooths only that, and its
trend is the leader's velocity. Odometry then brings the smoothed point back into the
follower's frame *now* (``marker_from_odometry``): the follower's own motion since the frame
is re-registered exactly, a Smith predictor whose model is the robot's exact kinematics.

A pose is (x_m, y_m, heading_rad) of the axle centre in the odometry frame; the camera is
``offset_l_m`` ahead of it (PAPER-NOTES). Not modelled: wheel slip (odometry is taken as
true over the few seconds the DES remembers), the camera's exposure delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from agc.firmware.control.des import TimedSmoother
from agc.firmware.control.odometry import wrap_angle

Pose = tuple[float, float, float]


def camera_point(pose: Pose, offset_l_m: float) -> tuple[float, float]:
    x, y, h = pose
    return x + offset_l_m * math.cos(h), y + offset_l_m * math.sin(h)


def marker_in_odometry(pose: Pose, offset_l_m: float, z_m: float,
                       theta_rad: float) -> tuple[float, float]:
    """Where a marker seen at range z and bearing theta is, in the odometry frame."""
    cx, cy = camera_point(pose, offset_l_m)
    a = pose[2] + theta_rad
    return cx + z_m * math.cos(a), cy + z_m * math.sin(a)


def marker_from_odometry(pose: Pose, offset_l_m: float, x_m: float,
                         y_m: float) -> tuple[float, float]:
    """(z, theta) of an odometry-frame point seen from the camera at ``pose``."""
    cx, cy = camera_point(pose, offset_l_m)
    return (math.hypot(x_m - cx, y_m - cy),
            wrap_angle(math.atan2(y_m - cy, x_m - cx) - pose[2]))


def to_robot_frame(heading_rad: float, vx: float, vy: float) -> tuple[float, float]:
    """An odometry-frame vector in the robot's frame (X forward, Y left)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return c * vx + s * vy, -s * vx + c * vy


@dataclass
class MarkerTrack:
    """The marker's smoothed position and velocity in the odometry frame: eqs. (11)-(14) on
    each coordinate (``TimedSmoother``)."""

    gamma: float
    lam: float
    x: TimedSmoother = field(init=False)
    y: TimedSmoother = field(init=False)

    def __post_init__(self) -> None:
        self.x, self.y = TimedSmoother(self.gamma, self.lam), TimedSmoother(self.gamma, self.lam)

    @property
    def samples(self) -> int:
        return self.x.samples

    def update(self, t_s: float, x_m: float, y_m: float) -> None:
        self.x.update(t_s, x_m)
        self.y.update(t_s, y_m)

    def position_at(self, t_s: float) -> tuple[float, float]:
        """The forecast (15) of the marker's position at ``t_s``."""
        return self.x.at(t_s), self.y.at(t_s)

    def velocity_mps(self) -> tuple[float, float]:
        """The trend: the leader's velocity in the odometry frame (0 before two samples)."""
        return self.x.trend_per_s, self.y.trend_per_s

    def reset(self) -> None:
        self.x.reset()
        self.y.reset()


@dataclass
class RadioVelocity:
    """The freshest leader broadcast and the weight the follower gives it.

    The weight goes towards 1 while the freshest broadcast is at most ``timeout_s`` old (and
    the heading offset is trusted), and towards 0 otherwise, by ``dt / blend_s`` each step,
    so the hand-over between the broadcast and the estimate is a ramp, never a step.

    ``offset_rad`` is the leader's odometry heading minus its heading in the follower's
    odometry frame: 0 for robots that booted aligned (the team is placed in formation), and
    learnt (``learn_offset``) while the leader drives straight, where the track's direction
    is its heading. Measured offsets more than ``MISMATCH_RAD`` from the one in use for
    ``SETTLE_S`` of such driving mean that one of the two odometries restarted (a firmware
    restart mid-route): the offset jumps to the measurement and is not trusted, the estimate
    taking over, until measurements have agreed with it to within ``AGREE_RAD`` for
    ``SETTLE_S``. (The track's direction is noisy at low speed: the trend's few cm/s of
    noise are a tenth of a radian at 0.2 m/s, hence ``min_speed_mps`` and the persistence.)
    """

    timeout_s: float
    blend_s: float
    offset_time_s: float
    u_mps: float = 0.0
    r_radps: float = 0.0
    heading_rad: float = 0.0
    received_s: float | None = None
    weight: float = 0.0
    offset_rad: float = 0.0
    trusted: bool = True
    agreeing_s: float = 0.0
    mismatching_s: float = 0.0

    MISMATCH_RAD = 0.5
    AGREE_RAD = 0.1
    SETTLE_S = 0.5

    def receive(self, now_s: float, u_mps: float, r_radps: float, heading_rad: float) -> None:
        self.u_mps, self.r_radps, self.heading_rad = u_mps, r_radps, heading_rad
        self.received_s = now_s

    def fresh(self, now_s: float) -> bool:
        return self.received_s is not None and now_s - self.received_s <= self.timeout_s

    def step(self, now_s: float, dt_s: float) -> float:
        """Move the weight one step; returns it."""
        rate = dt_s / self.blend_s
        target = 1.0 if self.trusted and self.fresh(now_s) else 0.0
        self.weight += max(-rate, min(rate, target - self.weight))
        return self.weight

    def velocity_mps(self, now_s: float) -> tuple[float, float]:
        """The leader's velocity in the follower's odometry frame: u along its heading,
        turned on by r since the broadcast (held when stale)."""
        age_s = 0.0 if self.received_s is None else now_s - self.received_s
        a = self.heading_rad - self.offset_rad + self.r_radps * age_s
        return self.u_mps * math.cos(a), self.u_mps * math.sin(a)

    def heading_at(self, now_s: float) -> float:
        """The leader's heading in the follower's odometry frame, turned on by r since the
        broadcast."""
        age_s = 0.0 if self.received_s is None else now_s - self.received_s
        return wrap_angle(self.heading_rad - self.offset_rad + self.r_radps * age_s)

    def learn_offset(self, now_s: float, track_mps: tuple[float, float], dt_s: float,
                     min_speed_mps: float = 0.2, max_turn_radps: float = 0.1) -> bool:
        """One step of the offset's first-order filter towards the heading minus the track's
        direction, when that direction is the heading: a fresh broadcast of a leader driving
        forward and straight, a track as fast as it says. Returns whether it learnt."""
        speed = math.hypot(*track_mps)
        if not self.fresh(now_s) or self.u_mps < min_speed_mps or \
                abs(self.r_radps) > max_turn_radps or abs(speed - self.u_mps) > 0.2 * self.u_mps:
            return False
        measured = wrap_angle(self.heading_rad - math.atan2(track_mps[1], track_mps[0]))
        error = wrap_angle(measured - self.offset_rad)
        self.mismatching_s = self.mismatching_s + dt_s if abs(error) > self.MISMATCH_RAD \
            else 0.0
        if self.mismatching_s >= self.SETTLE_S:
            self.offset_rad, self.trusted, self.agreeing_s = measured, False, 0.0
            self.mismatching_s = 0.0
            return True
        if abs(error) <= self.MISMATCH_RAD:
            gain = min(1.0, dt_s / self.offset_time_s)
            self.offset_rad = wrap_angle(self.offset_rad + gain * error)
        self.agreeing_s = self.agreeing_s + dt_s if abs(error) < self.AGREE_RAD else 0.0
        self.trusted = self.trusted or self.agreeing_s >= self.SETTLE_S
        return True
