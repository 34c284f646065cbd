"""How the emergency stop reaches every robot, fast, over a lossy radio. Pure.

While the stop is engaged, every ground-station tick (20 ms) sends it to each robot whose
telemetry does not yet show ``EMERGENCY_STOP``, as a unicast (so the radio's MAC retries it
three times on a missing acknowledgement), and every 100 ms as a broadcast too (for a robot
the station does not know). At 10 % frame loss a unicast attempt fails (frame or its
acknowledgement lost) about one time in five, all four MAC attempts together about once in
600, so the stop is in within one tick or two nearly always, and well within 100 ms. On
release the same goes for the release, until each robot's telemetry drops the flag (and at
most ``RELEASE_TICKS`` ticks).
"""

from __future__ import annotations

from collections.abc import Set as AbstractSet

BROADCAST16 = 0xFFFF
BROADCAST_PERIOD_S = 0.1
RELEASE_TICKS = 50


class StopSender:
    def __init__(self, robots: dict[int, int]) -> None:
        """``robots``: robot id -> its 16-bit radio address."""
        self.robots = dict(robots)
        self.engaged = False
        self._release_ticks = 0
        self._next_broadcast_s = 0.0

    def set(self, engaged: bool, now_s: float) -> None:
        if engaged != self.engaged:
            self.engaged, self._next_broadcast_s = engaged, now_s
            self._release_ticks = 0 if engaged else RELEASE_TICKS

    def due(self, now_s: float, stopped: AbstractSet[int]) -> list[int]:
        """Where to send the stop (or the release) now; ``stopped``: the robot ids whose
        latest telemetry shows ``EMERGENCY_STOP``."""
        if not self.engaged and self._release_ticks <= 0:
            return []
        if not self.engaged:
            self._release_ticks -= 1
        waiting = [addr for rid, addr in sorted(self.robots.items())
                   if (rid in stopped) != self.engaged]
        if now_s >= self._next_broadcast_s:
            self._next_broadcast_s = now_s + BROADCAST_PERIOD_S
            waiting.append(BROADCAST16)
        return waiting
