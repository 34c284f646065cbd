"""The drone as a point mass that follows velocity and yaw-rate set-points.

State in the local NED frame of its home (north, east, down in metres). Each axis's velocity
follows its set-point with a first-order response (``tau_s``), its change limited by the
acceleration limit, its magnitude by the speed limits; yaw follows a yaw-rate set-point.
The ground is down = 0: the copter cannot go below it and is ``landed`` when on it and not
climbing. The battery drains with time in the air.

Not modelled: attitude dynamics (roll and pitch are derived from the acceleration for
telemetry only), wind, the motors, GPS noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY_MPS2 = 9.81


@dataclass
class Quadcopter:
    tau_s: float = 0.4
    max_speed_xy_mps: float = 5.0
    max_speed_up_mps: float = 2.5
    max_speed_down_mps: float = 1.5
    max_accel_mps2: float = 3.0
    max_yaw_rate_radps: float = 1.5
    battery_capacity_s: float = 1200.0
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    flight_time_s: float = 0.0

    @property
    def landed(self) -> bool:
        return self.down_m >= -0.01 and self.vd_mps >= -0.01

    @property
    def altitude_m(self) -> float:
        return -self.down_m

    @property
    def battery_fraction(self) -> float:
        return max(0.0, 1.0 - self.flight_time_s / self.battery_capacity_s)

    def step(self, dt_s: float, v_ned: tuple[float, float, float], yaw_rate_radps: float,
             motors_on: bool) -> None:
        """Advance by ``dt_s`` towards the velocity set-point (m/s, NED)."""
        if not motors_on:
            v_ned, yaw_rate_radps = (0.0, 0.0, max(0.0, self.vd_mps)), 0.0
        vn, ve, vd = v_ned
        speed_xy = math.hypot(vn, ve)
        if speed_xy > self.max_speed_xy_mps:
            vn, ve = (v * self.max_speed_xy_mps / speed_xy for v in (vn, ve))
        vd = max(-self.max_speed_up_mps, min(self.max_speed_down_mps, vd))
        dv = [(target - now) * min(1.0, dt_s / self.tau_s)
              for target, now in ((vn, self.vn_mps), (ve, self.ve_mps), (vd, self.vd_mps))]
        limit = self.max_accel_mps2 * dt_s
        norm = math.sqrt(sum(d * d for d in dv))
        if norm > limit:
            dv = [d * limit / norm for d in dv]
        self.vn_mps += dv[0]
        self.ve_mps += dv[1]
        self.vd_mps += dv[2]
        self.north_m += self.vn_mps * dt_s
        self.east_m += self.ve_mps * dt_s
        self.down_m += self.vd_mps * dt_s
        if self.down_m >= 0.0:
            self.down_m = 0.0
            self.vn_mps = self.ve_mps = 0.0
            self.vd_mps = min(0.0, self.vd_mps)
        rate = max(-self.max_yaw_rate_radps, min(self.max_yaw_rate_radps, yaw_rate_radps))
        self.yaw_rate_radps = rate
        self.yaw_rad = math.remainder(self.yaw_rad + rate * dt_s, math.tau)
        self._attitude(dv, dt_s)
        if motors_on and not self.landed:
            self.flight_time_s += dt_s

    def _attitude(self, dv: list[float], dt_s: float) -> None:
        an, ae = dv[0] / dt_s, dv[1] / dt_s
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        forward, right = an * c + ae * s, -an * s + ae * c
        self.pitch_rad = -math.atan2(forward, GRAVITY_MPS2)
        self.roll_rad = math.atan2(right, GRAVITY_MPS2)
