"""What both apps share: boot of the radio and motor board, driving by (u, r), telemetry,
and the log. Runs on the scheduler's thread."""

from __future__ import annotations

import math
import sys
from typing import TextIO

from firmware.control.odometry import Odometry, wheel_speeds
from firmware.drivers.roboclaw import MotorBoard
from firmware.drivers.xbee_radio import XBeeRadio
from firmware.params import Params
from firmware.scheduler import Scheduler
from link import messages


class BootError(RuntimeError):
    """A device that does not answer as it should at boot; one clear line."""


class Log:
    """Lines stamped with the robot clock's time (never the OS time), to ``stream``."""

    def __init__(self, name: str, stream: TextIO = sys.stderr) -> None:
        self.name, self.stream = name, stream

    def __call__(self, now_s: float, text: str) -> None:
        print(f"[{now_s:10.3f}] {self.name}: {text}", file=self.stream, flush=True)

    def raw(self, text: str) -> None:
        print(text, file=self.stream, flush=True)


class RobotIO:
    def __init__(self, params: Params, motors: MotorBoard, radio: XBeeRadio | None) -> None:
        self.params = params
        self.motors = motors
        self.radio = radio
        self.motor_version = ""
        self._telemetry_seq = 0

    def boot(self) -> None:
        m = self.params.motors
        version = self.motors.read_version()
        if version is None or not self.motors.set_serial_timeout(m.serial_timeout_s):
            raise BootError(f"motor board at {self.motors.port.url} (address 0x{m.address:02X}) "
                            f"does not answer RoboClaw packet serial")
        self.motor_version = version
        self.motors.stop()
        if self.radio is not None:
            self.radio.configure({"RN": self.params.radio.min_backoff_exponent})

    def drive(self, u_mps: float, r_radps: float) -> bool:
        """Wheel speeds for (u, r), scaled together so neither wheel exceeds its limit."""
        self.begin_drive(u_mps, r_radps)
        return self.motors.finish_set_speeds()

    def begin_drive(self, u_mps: float, r_radps: float) -> None:
        m = self.params.motors
        left, right = wheel_speeds(u_mps, r_radps, m.track_m)
        peak = max(abs(left), abs(right))
        if peak > m.max_wheel_speed_mps:
            left, right = (v * m.max_wheel_speed_mps / peak for v in (left, right))
        self.motors.begin_set_speeds(round(left / m.metres_per_count),
                                     round(right / m.metres_per_count))

    def send_telemetry(self, now_s: float, scheduler: Scheduler | None, odometry: Odometry,
                       fields: dict) -> None:
        """One telemetry message: the pose, the scheduler's counters, and ``fields``."""
        if self.radio is None:
            return
        self._telemetry_seq = (self._telemetry_seq + 1) & 0xFFFF
        base = dict(z_m=math.nan, theta_rad=math.nan, gain_k_per_s=math.nan, z0_m=math.nan,
                    theta0_rad=math.nan, waypoint_id=0, x_m=odometry.x_m, y_m=odometry.y_m,
                    heading_rad=odometry.heading_rad,
                    overruns=min(0xFFFF, scheduler.overruns) if scheduler else 0,
                    missed_periods=min(0xFFFF, scheduler.stats.missed_periods) if scheduler
                    else 0)
        base.update(fields)
        msg = messages.Telemetry(robot_id=self.params.robot.robot_id, seq=self._telemetry_seq,
                                 t_ms=int(now_s * 1000) & 0xFFFFFFFF, **base)
        self.radio.send(self.params.radio.ground_station_addr16, msg)
