"""The processes of one run: the ground station and every firmware, each started in the run
directory with the command line its machine would use, its output going to its log.

Each process gets a session of its own, so a terminal's Ctrl-C (sent to the whole
foreground process group) reaches the harness only, which then stops the team in order:
SIGTERM to each, then their last ticks served until they have commanded their motors to zero
and exited (``stop``); a process still there after ``SHUTDOWN_TIMEOUT_S`` is killed. Used as
a context manager, every process is gone and every log closed when it is left, whatever
happened (an exception included).
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

SHUTDOWN_TIMEOUT_S = 15.0
POLL_PERIOD_S = 0.2
LOG_TAIL_LINES = 8


class Team:
    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.commands: dict[str, list[str]] = {}
        self._logs: list[IO] = []
        self._down: set[str] = set()
        self._polled_s = 0.0

    def __enter__(self) -> Team:
        return self

    def __exit__(self, *exc) -> None:
        self.kill_all()

    def log_path(self, name: str) -> Path:
        return self.run_dir / f"{name}.log"

    def start(self, name: str, command: list[str], append: bool = False) -> subprocess.Popen:
        """Start ``name`` (again, with ``append``: its log is kept and added to)."""
        log = self.log_path(name).open("a" if append else "w")
        self._logs.append(log)
        self.commands[name] = command
        self._down.discard(name)
        self.procs[name] = subprocess.Popen(command, cwd=self.run_dir, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        return self.procs[name]

    def kill(self, name: str) -> None:
        """SIGKILL (a crash, on purpose: ``hil/restarts.py``); it is down until started."""
        proc = self.procs[name]
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        proc.wait()
        self._down.add(name)

    def is_down(self, name: str) -> bool:
        return name in self._down

    def any_exited(self) -> bool:
        """A process that is not down on purpose has exited (looked at most every
        ``POLL_PERIOD_S`` of wall time: cheap enough for every turn of the world's loop)."""
        now = time.monotonic()
        if now - self._polled_s < POLL_PERIOD_S:
            return False
        self._polled_s = now
        return any(p.poll() is not None for n, p in self.procs.items() if n not in self._down)

    def exited(self) -> dict[str, int]:
        """Exit status of each process that has exited (and is not down on purpose)."""
        return {n: p.returncode for n, p in self.procs.items()
                if n not in self._down and p.poll() is not None}

    def stop(self, serve: Callable[[Callable[[], bool]], None]) -> None:
        """SIGTERM each process; ``serve(done)`` keeps time going for them until ``done()``
        (each has exited, or the timeout); then wait for (or kill) any left."""
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + SHUTDOWN_TIMEOUT_S

        def done() -> bool:
            return time.monotonic() > deadline or all(p.poll() is not None
                                                      for p in self.procs.values())

        serve(done)
        for p in self.procs.values():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def kill_all(self) -> None:
        """Every process gone (killed if need be), every log closed."""
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                p.wait()
        for log in self._logs:
            log.close()
        self._logs.clear()

    def exit_statuses(self) -> dict[str, int | None]:
        return {n: p.returncode for n, p in self.procs.items()}

    def tail(self, name: str) -> str:
        """The last lines of its log."""
        try:
            lines = self.log_path(name).read_text(errors="replace").splitlines(keepends=True)
        except OSError:
            return ""
        return "".join(lines[-LOG_TAIL_LINES:])
