"""The ground station's command counter, which must never repeat under a key, across
restarts and crashes. The file holds the first counter not yet handed out; the station
reserves ``block`` counters at a time (writing the file, atomically, before using any of
them), so a crash skips at most one block and never reuses a counter.
"""

from __future__ import annotations

import os
from pathlib import Path

from agc.groundstation.errors import GroundStationError

DEFAULT_BLOCK = 1000
MAX_COUNTER = 0xFFFFFFFF


class CounterError(GroundStationError, ValueError):
    """A counter file that cannot be read or written, holds no counter, or is used up."""


class CounterFile:
    def __init__(self, path: str | Path, block: int = DEFAULT_BLOCK) -> None:
        self.path, self.block = Path(path), block
        try:
            text = self.path.read_text().strip() if self.path.exists() else "1"
        except (OSError, ValueError) as exc:  # ValueError: not UTF-8
            raise CounterError(f"counter file {path}: unreadable ({exc})") from None
        try:
            self._next = int(text, 10)
        except ValueError:
            self._next = -1
        if not 0 <= self._next <= MAX_COUNTER:
            raise CounterError(f"counter file {path}: expected a counter from 0 to "
                               f"{MAX_COUNTER}, got {text[:40]!r}")
        self._limit = self._next  # nothing reserved yet

    def next(self) -> int:
        if self._next >= self._limit:
            self._reserve()
        value = self._next
        self._next += 1
        return value

    def _reserve(self) -> None:
        limit = self._next + self.block
        if limit > MAX_COUNTER:
            raise CounterError(f"counter file {self.path}: counters used up; rotate the key")
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            with open(tmp, "w") as f:
                f.write(f"{limit}\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            raise CounterError(f"counter file {self.path}: {exc.strerror}") from None
        self._limit = limit
