"""The ground station's command-line sources of waypoints, as text lines
(``groundstation/operator_input.py``): the harness's clicks port, a ``--waypoints`` file and
standard input (``--waypoints -``, typed while running).

A pixel click from the clicks port is due as soon as the drone has a position (it is on the
image of that moment); everything else (metres, and every line of a file or of standard
input) is due once the drone holds over the leader and has seen it. This module only reads,
parses and holds them: each due entry goes, with the name of where it came from, to the
station's one waypoint function (``GroundStation.place``), which anchors it and may refuse
it. A line that does not parse is counted and printed (one line on standard error), never
raised: the operator may mistype.

Runs on the station's loop; standard input is read on a thread of its own (``stdin_lines``).
"""

from __future__ import annotations

import queue
import sys
import threading
from dataclasses import dataclass

from agc.firmware.ports import Port
from agc.groundstation.operator_input import InputError, PixelWaypoint, parse_line
from agc.groundstation.waypoints import Entry


@dataclass(frozen=True)
class Given:
    """An operator's waypoint and where it came from (``clicks``, ``stdin``, ``FILE:LINE``),
    which is how a refusal names it."""

    source: str
    entry: Entry


def read_waypoint_file(path: str) -> list[Given]:
    """Every waypoint line of a file; ``InputError`` (one line, naming the file and line) for
    a file that cannot be read or a line that does not parse."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--waypoints {path}: {getattr(exc, 'strerror', None) or exc}") \
            from None
    given = []
    for number, line in enumerate(lines, 1):
        try:
            entry = parse_line(line)
        except InputError as exc:
            raise InputError(f"{path}:{number}: {exc}") from None
        if entry is not None:
            given.append(Given(f"{path}:{number}", entry))
    return given


def stdin_lines() -> queue.Queue:
    """Lines of standard input as they are typed, read on a daemon thread."""
    lines: queue.Queue = queue.Queue()

    def read() -> None:
        for line in sys.stdin:
            lines.put(line)

    threading.Thread(target=read, name="stdin", daemon=True).start()
    return lines


class LineSources:
    def __init__(self, clicks: Port | None = None, planned: list[Given] | None = None,
                 typed: queue.Queue | None = None) -> None:
        """``clicks``: the harness's clicks port; ``planned``: a file's waypoints; ``typed``:
        lines from standard input (``stdin_lines``)."""
        self.clicks, self.typed = clicks, typed
        self.input_errors = 0
        """Lines that did not parse."""
        self._clicked: list[Given] = []
        self._waiting: list[Given] = list(planned or [])
        self._click_buffer = b""

    def take(self, drone_known: bool, ready: bool) -> list[Given]:
        """The entries due now, in the order they came: clicks once ``drone_known``, the rest
        once ``ready`` (the drone holds over the leader and has seen it)."""
        self._read()
        due: list[Given] = []
        if drone_known:
            due, self._clicked = self._clicked, []
        if ready:
            due, self._waiting = due + self._waiting, []
        return due

    def _read(self) -> None:
        if self.clicks is not None:
            self._click_buffer += self.clicks.read_available()
            while b"\n" in self._click_buffer:
                line, self._click_buffer = self._click_buffer.split(b"\n", 1)
                self._take("clicks", line.decode("utf-8", "replace"))
        while self.typed is not None and not self.typed.empty():
            self._take("stdin", self.typed.get_nowait())

    def _take(self, source: str, line: str) -> None:
        try:
            entry = parse_line(line)
        except InputError as exc:
            self.input_errors += 1
            print(f"agc-gs: ignored: {source}: {exc}", file=sys.stderr, flush=True)
            return
        if entry is None:
            return
        given = Given(source, entry)
        if source == "clicks" and isinstance(entry, PixelWaypoint):
            self._clicked.append(given)
        else:
            self._waiting.append(given)
