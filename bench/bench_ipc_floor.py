"""The floor under a lockstep tick on this machine: the harness's exchanges with nothing else.

    python bench/bench_ipc_floor.py [--robots N] [--ticks N] [--work ADVANCE ANSWER FIRMWARE]

One "world" process and N "firmware" processes (the first a leader with one device port,
the others followers with two) do, every tick, exactly the exchanges a lockstep tick of
``agc-hil run`` does, and nothing else: the world sends each firmware a wake record over a
Unix socket; each firmware writes a request to each device pty, waits for the replies, writes
a speed command to its motor pty and sends a wait record; the world answers each request on
the pty at once, reads the commands, and when every firmware waits, the next tick. The
records have the sizes of the real ones (33-byte wake, 57-byte wait; 6-12 byte requests,
10-20 byte replies). No simulation, no decoding, no control law: what is left is the
system calls, the process wake-ups (a pty write reaches its reader through a kernel worker)
and the Python loop around them.

It prints the wall time per tick and what that floor allows: a 10 ms tick in ``t`` ms of
wall time is at most ``10 / t`` times real time, whatever the world and the firmware compute.
Compare with ``bench/bench_hil.py``'s per-tick wall time, measured in the same run of the
machine (the floor moves with the machine's load).

``--work`` (milliseconds) adds busy time standing for the computing: the world's advance
each tick (physics, air, operator, recorder), its answer to each device request (decoding, a
camera frame), and each firmware's computing after its replies. With the world's and the
firmware's measured CPU per tick it shows what a tick costs with that much computing on the
critical path, and what a given cut of it would buy.

``--servers`` measures a design the harness does not have (the proposal in ``docs/hil.md``,
"How fast"): each robot's devices answered by a server process of its own instead of by the
world, so the answers to several robots are computed on both cores at once; the world keeps
the advance and the lockstep records, and a server tells it (one byte on a socket) when its
robot's speed command is in, as shared poses and commands would need. The same ``--work``.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import struct
import time
import tty

WAKE = struct.Struct("<cd" + "Q" * 3)  # 33 bytes: tag, now, three ports' totals
WAIT = struct.Struct("<cd" + "QQ" * 3)  # 57 bytes
REQUEST, REPLY, COMMAND, ACK = b"r" * 12, b"R" * 20, b"c" * 12, b"\xff"
WARM_UP_TICKS = 20
"""Ticks run before the clock starts (the processes' first wake-ups)."""


def spin(seconds: float) -> None:
    """Busy for ``seconds`` of wall time: stands for computing (``--work``)."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def firmware(sock: socket.socket, ports: list[int], work_s: float) -> None:
    """One firmware's tick, for ever: wake, requests, replies, command, wait."""
    os.set_blocking(ports[0], True)
    for fd in ports:
        tty.setraw(fd)
    buf = bytearray(WAKE.size)
    while True:
        if sock.recv_into(buf, WAKE.size, socket.MSG_WAITALL) < WAKE.size:
            return
        for fd in ports:
            os.read(fd, 64) if select.select([fd], [], [], 0)[0] else None  # last acks
            os.write(fd, REQUEST)
        for fd in ports:
            got = 0
            while got < len(REPLY):
                select.select([fd], [], [])
                got += len(os.read(fd, 64))
        spin(work_s)
        os.write(ports[0], COMMAND)
        sock.sendall(WAIT.pack(b"W", 0.0, *([0] * 6)))


def _advance_and_wake(socks: list[socket.socket], tick: int, advance_s: float) -> None:
    """The world's advance (busy time) and a wake record to each firmware."""
    spin(advance_s)
    for sock in socks:
        sock.sendall(WAKE.pack(b"K", tick * 0.01, 0, 0, 0))


def world(socks: list[socket.socket], masters: list[list[int]], ticks: int,
          advance_s: float, answer_s: float) -> float:
    """Serve the firmware for ``ticks`` ticks; the wall seconds per tick."""
    poller = select.epoll()
    owner = {}
    for i, (sock, fds) in enumerate(zip(socks, masters, strict=True)):
        poller.register(sock.fileno(), select.EPOLLIN)
        owner[sock.fileno()] = (i, None)
        for k, fd in enumerate(fds):
            os.set_blocking(fd, False)
            poller.register(fd, select.EPOLLIN)
            owner[fd] = (i, k)
    pending = {fd: 0 for fds in masters for fd in fds}
    start = None
    for tick in range(ticks + WARM_UP_TICKS):
        if tick == WARM_UP_TICKS:
            start = time.perf_counter()
        _advance_and_wake(socks, tick, advance_s)
        waiting = 0
        commands_left = len(socks)
        while waiting < len(socks) or commands_left:
            for fd, _ in poller.poll():
                i, k = owner[fd]
                if k is None:
                    socks[i].recv(WAIT.size)
                    waiting += 1
                    continue
                pending[fd] += len(os.read(fd, 4096))
                while pending[fd] >= len(REQUEST):  # a request or a command: same size
                    pending[fd] -= len(REQUEST)
                    command = _is_command(fd, i, masters)
                    spin(0.0 if command else answer_s)
                    os.write(fd, ACK if command else REPLY)
                    commands_left -= command
    assert start is not None
    return (time.perf_counter() - start) / ticks


def server(world_sock: socket.socket, fds: list[int], answer_s: float) -> None:
    """``--servers``: one robot's devices, for ever: each request answered, each speed
    command acknowledged and reported to the world."""
    poller = select.epoll()
    for fd in fds:
        os.set_blocking(fd, False)
        poller.register(fd, select.EPOLLIN)
    pending = {fd: 0 for fd in fds}
    served = 0
    while True:
        for fd, _ in poller.poll():
            try:
                data = os.read(fd, 4096)
            except OSError:
                return
            pending[fd] += len(data)
            while pending[fd] >= len(REQUEST):
                pending[fd] -= len(REQUEST)
                command = False
                if fd == fds[0]:
                    served += 1
                    command = served % 2 == 0
                spin(0.0 if command else answer_s)
                os.write(fd, ACK if command else REPLY)
                if command:
                    world_sock.sendall(b"d")


def world_of_servers(socks: list[socket.socket], servers: list[socket.socket], ticks: int,
                     advance_s: float) -> float:
    """``--servers``: the world's side: advance, wake, and wait for every firmware's wait
    record and every server's word that its robot's command is in."""
    poller = select.epoll()
    kind = {}
    for sock in socks:
        poller.register(sock.fileno(), select.EPOLLIN)
        kind[sock.fileno()] = (sock, WAIT.size)
    for sock in servers:
        poller.register(sock.fileno(), select.EPOLLIN)
        kind[sock.fileno()] = (sock, 1)
    start = None
    for tick in range(ticks + WARM_UP_TICKS):
        if tick == WARM_UP_TICKS:
            start = time.perf_counter()
        _advance_and_wake(socks, tick, advance_s)
        left = len(socks) + len(servers)
        while left:
            for fd, _ in poller.poll():
                sock, size = kind[fd]
                sock.recv(size)
                left -= 1
    assert start is not None
    return (time.perf_counter() - start) / ticks


_served: dict[int, int] = {}


def _is_command(fd: int, i: int, masters: list[list[int]]) -> bool:
    """The motor port's second message of a tick is the speed command (no reply awaited)."""
    if fd != masters[i][0]:
        return False
    _served[fd] = _served.get(fd, 0) + 1
    return _served[fd] % 2 == 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=3, help="leader + followers (default 3)")
    ap.add_argument("--ticks", type=int, default=5000, help="ticks measured (default 5000)")
    ap.add_argument("--work", type=float, nargs=3, default=(0.0, 0.0, 0.0),
                    metavar=("ADVANCE_MS", "ANSWER_MS", "FIRMWARE_MS"),
                    help="busy time standing for computing: the world's advance each tick, "
                         "its answer to each request, each firmware's after its replies")
    ap.add_argument("--servers", action="store_true",
                    help="each robot's devices answered by a process of its own (a design "
                         "the harness does not have), not by the world")
    args = ap.parse_args()
    socks, masters, pids, servers = [], [], [], []
    for i in range(args.robots):
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        pairs = [os.openpty() for _ in range(1 if i == 0 else 2)]
        pid = os.fork()
        if pid == 0:
            parent.close()
            for m, _ in pairs:
                os.close(m)
            try:
                firmware(child, [s for _, s in pairs], args.work[2] / 1e3)
            finally:
                os._exit(0)
        child.close()
        for _, s in pairs:
            os.close(s)
        socks.append(parent)
        masters.append([m for m, _ in pairs])
        pids.append(pid)
        if args.servers:
            ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            spid = os.fork()
            if spid == 0:
                ours.close()
                try:
                    server(theirs, masters[-1], args.work[1] / 1e3)
                finally:
                    os._exit(0)
            theirs.close()
            for m in masters[-1]:
                os.close(m)
            servers.append(ours)
            pids.append(spid)
    try:
        if args.servers:
            per_tick_s = world_of_servers(socks, servers, args.ticks, args.work[0] / 1e3)
        else:
            per_tick_s = world(socks, masters, args.ticks, args.work[0] / 1e3,
                               args.work[1] / 1e3)
    finally:
        for sock in socks + servers:
            sock.close()
        for pid in pids:
            os.kill(pid, 9) if args.servers else None
            os.waitpid(pid, 0)
    how = "devices in a server per robot" if args.servers else "devices in the world"
    print(f"{args.robots} robots, {how}, {args.ticks} ticks: {per_tick_s * 1e3:.3f} ms of wall "
          f"time a tick: at most x{0.01 / per_tick_s:.1f} real time for a 10 ms tick")


if __name__ == "__main__":
    main()
