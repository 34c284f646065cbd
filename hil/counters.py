"""The counters on the air, watched across their wraps: every robot's telemetry ``seq``
(16 bits) and ``t_ms`` (32 bits), and every command sender's ``seq``, ``t_ms`` and
authentication counter (32 bits, never wrapping; a robot's too, for its sealed telemetry and
broadcasts: one counter), as a perfect monitor hears the frames
put on the air (``Air.sniffers``; a MAC retransmission, which repeats its MAC sequence
number, is counted once).

For each stream: frames, first and last value, how many times it wrapped, how often it went
backwards (a sender restarted: its ``seq`` starts again), and for ``t_ms`` how far the
stamp lags the sender's clock as the world knows it (world time plus the lockstep epoch):
a clock that drifts, or a stamp that wraps wrongly, shows there. The comparisons are
``link/wrap.py``'s. Commands are read without checking their tag (the robots do that).
Not watched: the MAVLink link's own sequence numbers (pymavlink's).
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from agc.link import auth, messages, wrap

TELEMETRY_HEAD = struct.Struct("<BHI")
"""robot_id, seq, t_ms: the start of a telemetry message's fields."""
COMMAND_HEAD = struct.Struct("<HI")
"""seq, t_ms: the start of every command's fields."""


class Stream:
    """One sender's counter of ``bits`` bits, taken in the order heard."""

    def __init__(self, bits: int) -> None:
        self.bits = bits
        self.frames = 0
        self.first: int | None = None
        self.last: int | None = None
        self.wraps = 0
        """Steps forward past the top, back to small values."""
        self.backwards = 0
        """Steps back: the sender started again (a restarted firmware's ``seq`` starts at
        its first value again; a restarted station's goes on ahead of its last)."""

    def update(self, value: int) -> None:
        self.frames += 1
        if self.last is None:
            self.first = value
        elif wrap.diff(value, self.last, self.bits) <= 0:
            self.backwards += 1
        elif value < self.last:
            self.wraps += 1
        self.last = value

    def report(self) -> dict:
        return {"frames": self.frames, "first": self.first, "last": self.last,
                "wraps": self.wraps, "backwards": self.backwards}


class Lag:
    """How far ``t_ms`` stamps lag the sender's clock (ms; min and max)."""

    def __init__(self) -> None:
        self.unwrapped = wrap.Unwrapped(wrap.T_MS_BITS)
        self.min_ms: int | None = None
        self.max_ms: int | None = None

    def update(self, t_ms: int, clock_ms: int) -> None:
        stamped = self.unwrapped.update(t_ms)
        lag = clock_ms - stamped
        self.min_ms = lag if self.min_ms is None else min(self.min_ms, lag)
        self.max_ms = lag if self.max_ms is None else max(self.max_ms, lag)

    def report(self) -> dict:
        return {"wraps": self.unwrapped.wraps, "lag_min_ms": self.min_ms,
                "lag_max_ms": self.max_ms}


class CounterWatch:
    def __init__(self, now_s: Callable[[], float], epoch_ms: int) -> None:
        """``now_s``: the world's time; ``epoch_ms``: the lockstep epoch the processes'
        clocks add to it (``[soak] clock_start_ms``)."""
        self.now_s, self.epoch_ms = now_s, epoch_ms
        self.seqs: dict[str, Stream] = {}
        self.stamps: dict[str, Lag] = {}
        self.counters: dict[str, Stream] = {}
        self._last_mac: dict[tuple[int, int], int] = {}

    def __call__(self, frame) -> None:
        """An Air sniffer: one data frame put on the air."""
        src = (int(frame.src_mode), frame.src_addr or 0)
        if self._last_mac.get(src) == frame.seq:
            return  # a retransmission
        self._last_mac[src] = frame.seq
        p = frame.payload
        clock_ms = self.epoch_ms + round(self.now_s() * 1000)
        if p[:2] == bytes((messages.TYPE_TELEMETRY, messages.VERSION)) and \
                len(p) >= 2 + TELEMETRY_HEAD.size:
            robot_id, seq, t_ms = TELEMETRY_HEAD.unpack_from(p, 2)
            self._heard(f"telemetry robot {robot_id}", seq, t_ms, clock_ms)
        elif p[:2] == bytes((messages.TYPE_TELEMETRY, auth.AUTH_VERSION)) and \
                len(p) >= auth.HEADER.size + TELEMETRY_HEAD.size:  # sealed: its fields follow
            _, _, _, sender, counter = auth.HEADER.unpack_from(p)
            robot_id, seq, t_ms = TELEMETRY_HEAD.unpack_from(p, auth.HEADER.size)
            self._heard(f"telemetry robot {robot_id}", seq, t_ms, clock_ms)
            self.counters.setdefault(f"0x{sender:04X}", Stream(32)).update(counter)
        elif len(p) >= auth.HEADER.size + COMMAND_HEAD.size and \
                p[0] in messages.COMMAND_TYPES and p[1] == auth.AUTH_VERSION:
            kind, _, _, sender, counter = auth.HEADER.unpack_from(p)
            seq, t_ms = COMMAND_HEAD.unpack_from(p, auth.HEADER.size)
            self._heard(f"commands 0x{sender:04X} type 0x{kind:02X}", seq, t_ms, clock_ms)
            self.counters.setdefault(f"0x{sender:04X}", Stream(32)).update(counter)

    def _heard(self, name: str, seq: int, t_ms: int, clock_ms: int) -> None:
        self.seqs.setdefault(name, Stream(wrap.SEQ_BITS)).update(seq)
        self.stamps.setdefault(name, Lag()).update(t_ms, clock_ms)

    def report(self) -> dict:
        """``seq`` and ``t_ms`` by stream, the authentication ``counter`` by sender."""
        return {"seq": {n: s.report() for n, s in sorted(self.seqs.items())},
                "t_ms": {n: s.report() for n, s in sorted(self.stamps.items())},
                "counter": {n: s.report() for n, s in sorted(self.counters.items())}}
