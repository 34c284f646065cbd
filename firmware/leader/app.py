"""The leader app: the task table around ``leader_step``, on the board's devices."""

from __future__ import annotations

from agc.firmware.leader.logic import LeaderInputs, leader_step, new_state
from agc.firmware.params import Params
from agc.firmware.robot import Log, RobotIO
from agc.firmware.scheduler import Scheduler, Task
from agc.link.messages import RobotState, StopCommand, WaypointCommand

CONTROL_BUDGET_S = 0.005
TELEMETRY_BUDGET_S = 0.002


class LeaderApp:
    def __init__(self, params: Params, io: RobotIO, log: Log) -> None:
        if io.radio is None:
            raise ValueError("the leader needs its radio")
        self.params, self.io, self.log = params, io, log
        self.state = new_state(params)
        self.scheduler: Scheduler | None = None
        self._last_state = RobotState.NONE

    def tasks(self) -> list[Task]:
        return [Task("control", self.params.scheduler.rate_hz, CONTROL_BUDGET_S, self.control),
                Task("telemetry", self.params.radio.telemetry_rate_hz, TELEMETRY_BUDGET_S,
                     self.telemetry)]

    def control(self, now_s: float) -> None:
        assert self.io.radio is not None
        received = [r.message for r in self.io.radio.poll()]
        commands = tuple(m for m in received if isinstance(m, WaypointCommand))
        stops = tuple(m for m in received if isinstance(m, StopCommand))
        encoders = self.io.motors.read_encoders()
        u, r = leader_step(self.state, LeaderInputs(now_s, encoders, commands, stops),
                           self.params)
        self.io.drive(u, r)
        if self.state.state != self._last_state:
            self.log(now_s, f"state {self.state.state.name or 'IDLE'} "
                            f"(waypoint {self.state.waypoint_id})")
            self._last_state = self.state.state

    def telemetry(self, now_s: float) -> None:
        s = self.state
        self.io.send_telemetry(now_s, self.scheduler, s.odometry, dict(
            state=s.state, waypoint_id=s.waypoint_id, u_mps=s.u_mps, r_radps=s.r_radps))

    def shutdown(self) -> None:
        self.io.motors.stop()
