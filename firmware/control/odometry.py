"""Differential-drive odometry from quadrature encoder counts. Pure; no clock needed.

Each update takes the two cumulative encoder counts (signed 32-bit, as the motor board
reports them; wrap-around is handled) and integrates the arc exactly: for a step with
travelled distance ds and heading change dh, the pose moves along a circular arc, which is
exact when the wheel speeds were constant over the step. Not modelled: wheel slip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def counts_delta(new: int, old: int) -> int:
    """new - old for signed 32-bit counters, across wrap-around."""
    return ((new - old + 2**31) % 2**32) - 2**31


@dataclass
class Odometry:
    metres_per_count: float
    track_m: float
    """Distance between the wheels' contact points."""
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    _left: int | None = None
    _right: int | None = None

    def update(self, left_counts: int, right_counts: int) -> tuple[float, float]:
        """Take the cumulative counts; returns (ds_m, dheading_rad) of this step."""
        if self._left is None or self._right is None:
            self._left, self._right = left_counts, right_counts
            return 0.0, 0.0
        dl = counts_delta(left_counts, self._left) * self.metres_per_count
        dr = counts_delta(right_counts, self._right) * self.metres_per_count
        self._left, self._right = left_counts, right_counts
        ds, dh = (dl + dr) / 2.0, (dr - dl) / self.track_m
        self.advance(ds, dh)
        return ds, dh

    def advance(self, ds_m: float, dheading_rad: float) -> None:
        h = self.heading_rad
        if abs(dheading_rad) < 1e-9:
            self.x_m += ds_m * math.cos(h + dheading_rad / 2)
            self.y_m += ds_m * math.sin(h + dheading_rad / 2)
        else:
            radius = ds_m / dheading_rad
            self.x_m += radius * (math.sin(h + dheading_rad) - math.sin(h))
            self.y_m -= radius * (math.cos(h + dheading_rad) - math.cos(h))
        self.heading_rad = wrap_angle(h + dheading_rad)

    def to_robot_frame(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(distance, bearing) of an odometry-frame point from the axle centre, bearing CCW from
        the heading."""
        dx, dy = x_m - self.x_m, y_m - self.y_m
        return math.hypot(dx, dy), wrap_angle(math.atan2(dy, dx) - self.heading_rad)

    def from_robot_frame(self, d_m: float, alpha_rad: float) -> tuple[float, float]:
        """Odometry-frame point at distance d and bearing alpha from the axle centre."""
        a = self.heading_rad + alpha_rad
        return self.x_m + d_m * math.cos(a), self.y_m + d_m * math.sin(a)


def wrap_angle(a_rad: float) -> float:
    """Into (-pi, pi]."""
    a = math.fmod(a_rad + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi


def wheel_speeds(u_mps: float, r_radps: float, track_m: float) -> tuple[float, float]:
    """(left, right) wheel ground speeds in m/s for forward speed u and yaw rate r."""
    return u_mps - r_radps * track_m / 2.0, u_mps + r_radps * track_m / 2.0
