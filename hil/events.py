"""A discrete-event queue: the emulated air's only notion of time.

Whoever drives the queue decides what time is: the standalone ``agc-air`` advances it to the
wall clock, the harness advances it in lockstep with the world. Handlers always see the time
the event was scheduled for (``queue.now_s``), never the time it happened to be processed, so
the same inputs give the same results however late the driver runs.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(order=True)
class Event:
    time_s: float
    order: int
    fn: Callable[..., Any] = field(compare=False)
    args: tuple = field(compare=False, default=())
    cancelled: bool = field(compare=False, default=False)

    def cancel(self) -> None:
        self.cancelled = True


class EventQueue:
    """Events in (time, scheduling order) order. Not thread-safe: one driver thread."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.now_s = start_s
        self._heap: list[Event] = []
        self._order = itertools.count()
        self.runner: Callable[[Event], None] | None = None
        """Runs each event instead of calling it directly (a profiler's hook), or None."""

    def at(self, time_s: float, fn: Callable[..., Any], *args: Any) -> Event:
        """Run ``fn(*args)`` at ``time_s`` (not before ``now_s``)."""
        event = Event(max(time_s, self.now_s), next(self._order), fn, args)
        heapq.heappush(self._heap, event)
        return event

    def after(self, delay_s: float, fn: Callable[..., Any], *args: Any) -> Event:
        return self.at(self.now_s + delay_s, fn, *args)

    def next_time_s(self) -> float | None:
        while self._heap and self._heap[0].cancelled:
            heapq.heappop(self._heap)
        return self._heap[0].time_s if self._heap else None

    def run_until(self, time_s: float) -> int:
        """Run every event due at or before ``time_s``, then set ``now_s`` to it.
        Returns how many events ran."""
        ran = 0
        while True:
            nxt = self.next_time_s()
            if nxt is None or nxt > time_s:
                break
            event = heapq.heappop(self._heap)
            self.now_s = event.time_s
            if self.runner is None:
                event.fn(*event.args)
            else:
                self.runner(event)
            ran += 1
        self.now_s = max(self.now_s, time_s)
        return ran
