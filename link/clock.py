"""The wall clock for the standalone air (``agc-air``). The only module in ``link/`` that
reads the OS time; the harness drives the air's event queue from its own clock instead."""

from __future__ import annotations

import time


class WallClock:
    """Seconds since this clock was made, from the monotonic clock (never jumps)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()
        self.epoch_s = time.time()
        """Wall-clock date of ``now_s() == 0``, for pcap timestamps."""

    def now_s(self) -> float:
        return time.monotonic() - self._t0
