"""The scripted operator: until the ground station joins the loop, it stands in for it.

On its own radio in the world, at 50 Hz, it sends the leader (d, alpha) to the current
waypoint computed from the leader's true pose (what perfect drone vision would give), exactly
as the ground station will send them; it advances to the next waypoint when the leader's
telemetry reports the current one reached. It sends each scheduled formation change to its
follower a few times (the follower's telemetry echoes it: the acknowledgement).
"""

from __future__ import annotations

import math
from collections import Counter

from hil.scenario import Scenario
from hil.world import World
from link import messages, xbee
from link.messages import RobotState, WaypointCommand, WaypointFlags

ADDR16 = 0x0001
RATE_HZ = 50.0
FORMATION_REPEATS = 5


class ScriptedOperator:
    def __init__(self, world: World, scenario: Scenario) -> None:
        self.world, self.scenario = world, scenario
        self.radio = world.add_radio("operator", ADDR16, self._from_radio)
        self.radio.params.values["RN"] = 3
        self.decoder = xbee.XBeeDecoder(2)
        self.receiver = messages.MessageReceiver()
        self.leader = world.rigs[scenario.leader.name].robot
        self.leader_addr = scenario.leader.addr16
        self.addr_of = {r.name: r.addr16 for r in scenario.robots}
        self.id_of = {r.name: r.robot_id for r in scenario.robots}
        self.current = 0
        self.reached_s: list[float] = []
        self.complete_s: float | None = None
        self.telemetry: dict[int, messages.Telemetry] = {}
        self.telemetry_log: list[tuple[float, messages.Telemetry]] = []
        self.tx_status: Counter[int] = Counter()
        self._seq = 0
        self._frame_id = 0
        self._formation_sends: list[tuple[float, str, float, float, int]] = [
            (c.t_s, c.robot, c.z0_m, c.theta0_rad, FORMATION_REPEATS)
            for c in scenario.formation_changes]
        world.every(1.0 / RATE_HZ, self.tick)

    @property
    def waypoint_id(self) -> int:
        return min(self.current, len(self.scenario.waypoints) - 1) + 1

    def tick(self, now_s: float) -> None:
        self._send_formation(now_s)
        last = len(self.scenario.waypoints) - 1
        wx, wy = self.scenario.waypoints[min(self.current, last)]
        dx, dy = wx - self.leader.x_m, wy - self.leader.y_m
        d = math.hypot(dx, dy)
        alpha = math.remainder(math.atan2(dy, dx) - self.leader.heading_rad, math.tau)
        flags = WaypointFlags.LAST if self.current >= last else WaypointFlags.NONE
        self._seq = (self._seq + 1) & 0xFFFF
        self._send(self.leader_addr, WaypointCommand(self._seq, int(now_s * 1000),
                                                     self.waypoint_id, flags, d, alpha))
        if self.complete_s is not None and now_s - self.complete_s >= self.scenario.settle_s:
            self.world.stop_reason = "mission complete"

    def _send_formation(self, now_s: float) -> None:
        keep = []
        for t_s, robot, z0, th0, left in self._formation_sends:
            if t_s <= now_s:
                self._seq = (self._seq + 1) & 0xFFFF
                self._send(self.addr_of[robot], messages.FormationCommand(
                    self._seq, int(now_s * 1000), self.id_of[robot], z0, th0))
                left -= 1
            if left > 0:
                keep.append((t_s, robot, z0, th0, left))
        self._formation_sends = keep

    def _send(self, dest16: int, msg: messages.Message) -> None:
        self._frame_id = self._frame_id % 255 + 1
        self.radio.from_host(xbee.encode(xbee.TxRequest16(self._frame_id, dest16, 0,
                                                          messages.encode(msg))))

    def _from_radio(self, data: bytes) -> None:
        now_s = self.world.events.now_s
        for frame in self.decoder.feed(data):
            if isinstance(frame, xbee.TxStatus):
                self.tx_status[frame.status] += 1
            elif isinstance(frame, xbee.Rx16):
                msg = self.receiver.accept(frame.data)
                if isinstance(msg, messages.Telemetry):
                    self._on_telemetry(now_s, msg)

    def _on_telemetry(self, now_s: float, msg: messages.Telemetry) -> None:
        self.telemetry[msg.robot_id] = msg
        self.telemetry_log.append((now_s, msg))
        if (msg.robot_id == 0 and msg.state & RobotState.WAYPOINT_REACHED
                and msg.waypoint_id == self.current + 1
                and self.current < len(self.scenario.waypoints)):
            self.reached_s.append(now_s)
            self.current += 1
            if self.current == len(self.scenario.waypoints):
                self.complete_s = now_s
