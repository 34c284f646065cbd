"""The time master's side of the lockstep protocol (see ``firmware/lockstep_clock.py``).

``TimeMaster`` accepts participants on a Unix socket, reads their ``hello`` (the pty paths of
their ports, which the world maps to its devices) and ``wait`` messages, and sends ``wake``.
It knows nothing of physics: the world asks it who is ready and whom to wake.
"""

from __future__ import annotations

import json
import os
import socket
from dataclasses import dataclass, field
from typing import Protocol


class MasterError(RuntimeError):
    pass


class WorldPort(Protocol):
    """The world's end of one participant port, as the master sees it."""

    consumed: int
    delivered: int


@dataclass
class Participant:
    name: str
    sock: socket.socket
    pid: int = 0
    ports: dict[str, WorldPort] = field(default_factory=dict)
    waiting: bool = False
    until_s: float = 0.0
    wake_on: dict[str, int] = field(default_factory=dict)
    written: dict[str, int] = field(default_factory=dict)
    buffer: bytes = b""
    closed: bool = False
    base_consumed: dict[str, int] = field(default_factory=dict)
    base_delivered: dict[str, int] = field(default_factory=dict)
    """The ports' totals when this participant said hello: its own count from zero (a
    firmware started again on ports that have carried bytes before)."""

    def consumed_all(self) -> bool:
        return all(self.ports[n].consumed - self.base_consumed.get(n, 0) >= w
                   for n, w in self.written.items())

    def has_input(self) -> bool:
        return any(self.delivered(n) >= total for n, total in self.wake_on.items())

    def delivered(self, name: str) -> int:
        return self.ports[name].delivered - self.base_delivered.get(name, 0)


class TimeMaster:
    def __init__(self, path: str) -> None:
        self.path = path
        if os.path.exists(path):
            os.unlink(path)
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(path)
        self.server.listen(16)
        self.participants: list[Participant] = []
        self._unnamed: list[Participant] = []

    def fds(self) -> list:
        return [self.server] + [p.sock for p in self._unnamed + self.participants if not p.closed]

    def accept(self) -> socket.socket:
        sock, _ = self.server.accept()
        self._unnamed.append(Participant("?", sock))
        return sock

    def receive(self, sock: socket.socket, name_ports, now_s: float) -> bool:
        """Read what ``sock`` sent; answer a hello with a welcome at ``now_s``.
        ``name_ports(paths) -> (name, {port: WorldPort})`` maps a hello to a participant.
        False for a socket whose participant was dropped already."""
        p = next((x for x in self._unnamed + self.participants if x.sock is sock), None)
        if p is None:
            return False
        try:
            data = sock.recv(65536)
        except ConnectionResetError:
            data = b""
        if not data:
            p.closed = True
            return True
        p.buffer += data
        while b"\n" in p.buffer:
            line, p.buffer = p.buffer.split(b"\n", 1)
            msg = json.loads(line)
            if "hello" in msg:
                p.name, p.ports = name_ports(msg["hello"]["ports"])
                p.pid = msg["hello"].get("pid", 0)
                p.base_consumed = {n: wp.consumed for n, wp in p.ports.items()}
                p.base_delivered = {n: wp.delivered for n, wp in p.ports.items()}
                self._unnamed.remove(p)
                self.participants.append(p)
                self.participants.sort(key=lambda x: x.name)
                self._send(p, {"welcome": {"now_s": now_s}})
            elif "wait" in msg:
                w = msg["wait"]
                p.waiting, p.until_s = True, float(w["until_s"])
                p.wake_on, p.written = dict(w["wake_on"]), w["written"]
        return True

    def wake(self, p: Participant, now_s: float) -> None:
        p.waiting = False
        self._send(p, {"wake": {"now_s": now_s,
                                "delivered": {n: p.delivered(n) for n in p.ports}}})

    def _send(self, p: Participant, msg: dict) -> None:
        try:
            p.sock.sendall((json.dumps(msg) + "\n").encode())
        except OSError:
            p.closed = True

    def close(self) -> None:
        for p in self._unnamed + self.participants:
            p.sock.close()
        self.server.close()
        if os.path.exists(self.path):
            os.unlink(self.path)
