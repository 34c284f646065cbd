"""The processes of a mission, found by where they run: every process of a run (the harness,
each firmware, the ground station) has its working directory in the mission's directory, in
whatever session it started itself. So ``under(dir)`` lists them even when their parent is
gone, and ``end(dir)`` leaves none behind.

Linux only (``/proc``, ``pidfd_open``). A process that has exited but not yet been reaped (a
zombie) has no working directory and holds no pty: it is not listed.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import time
from pathlib import Path

PROC = Path("/proc")


def under(root: Path) -> dict[int, str]:
    """pid -> command line of every process (but this one) whose working directory is
    ``root`` or inside it."""
    root = Path(os.path.realpath(root))
    out = {}
    for entry in PROC.iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cwd = Path(os.readlink(entry / "cwd"))
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:  # gone, a zombie, or not ours to look at
            continue
        if cwd == root or root in cwd.parents:
            out[int(entry.name)] = cmdline.replace(b"\0", b" ").decode(errors="replace").strip()
    return out


def wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    """Wait (on pidfds, not by polling) until every process of ``pids`` has exited, at most
    ``timeout_s``; the pids still running."""
    fds: dict[int, int] = {}
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            fds[pid] = os.pidfd_open(pid)
    deadline = time.monotonic() + timeout_s
    try:
        while fds and (left := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select(list(fds.values()), [], [], left)
            for pid, fd in list(fds.items()):
                if fd in ready:
                    os.close(fds.pop(pid))
    finally:
        for fd in fds.values():
            os.close(fd)
    return list(fds)


def end(root: Path, grace_s: float = 5.0) -> dict[int, str]:
    """Every process under ``root`` gone: given ``grace_s`` to exit by itself (a firmware
    exits when its lockstep clock's socket closes), then SIGKILL. The ones that had to be
    killed (pid -> command line)."""
    killed: dict[int, str] = {}
    for _ in range(3):  # a second look, for one started while the first were ending
        found = under(root)
        if not found:
            break
        left = wait_gone(list(found), grace_s)
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        wait_gone(left, 5.0)
        killed |= {pid: found[pid] for pid in left}
    return killed
