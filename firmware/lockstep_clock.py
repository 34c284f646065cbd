"""The lockstep clock: time comes from a time master (the harness's world), as in PX4 and
ArduPilot SITL lockstep. Spec: ``lockstep:unix:/path/to/clock.sock``.

Protocol (one JSON object a line over a Unix stream socket):
  -> {"hello": {"pid": N, "ports": {"radio": "/dev/pts/3", ...}}}
  <- {"welcome": {"now_s": T}}
  -> {"wait": {"until_s": T, "written": {port: total}, "wake_on": {port: total}}}
  <- {"wake": {"now_s": T, "delivered": {port: total}}}
A participant that would sleep (or wait for input) says until when and how many bytes it has
written on each port; the master advances time only when every participant waits and it has
consumed those bytes, and wakes a participant at its deadline, or as soon as it has delivered
the total named in ``wake_on`` on a port (counts are totals since the start, so no race
between the two sides can lose a wake). After a wake the clock waits (on the OS, briefly)
until every byte the master says it delivered is readable, so what the firmware reads does
not depend on how the OS schedules the ptys. Time stands still while the firmware runs.
"""

from __future__ import annotations

import json
import os
import select
import socket
import time
from collections.abc import Mapping

from agc.firmware.clock import ClockError

DELIVERY_TIMEOUT_S = 10.0
FAST_PATH_S = 0.05
"""How long (wall time) ``wait_for_input`` first waits on the port itself: the master answers a
request/response device at once without advancing time, so the reply usually comes without
a round trip to the master. If it does not come, the wait goes through the master."""


class LockstepClock:
    def __init__(self, arg: str) -> None:
        kind, _, path = arg.partition(":")
        if kind != "unix" or not path:
            raise ClockError(f"lockstep clock needs lockstep:unix:PATH, got lockstep:{arg}")
        self.path = path
        self._sock: socket.socket | None = None
        self._rfile = None
        self._now = 0.0
        self._ports: Mapping[str, object] = {}

    def bind_ports(self, ports: Mapping[str, object]) -> None:
        try:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self._sock.connect(self.path)
        except OSError as exc:
            raise ClockError(f"cannot reach the time master at {self.path}: "
                             f"{exc.strerror}") from None
        self._rfile = self._sock.makefile("r", encoding="utf-8")
        self._ports = ports
        for port in ports.values():
            port.waiter = self
        self._send({"hello": {"pid": os.getpid(),
                              "ports": {n: p.url for n, p in ports.items()}}})
        self._now = self._receive("welcome")["now_s"]

    def now_s(self) -> float:
        return self._now

    def sleep_until(self, deadline_s: float) -> None:
        self._wait(deadline_s, {})

    def wait_for_input(self, port, n_bytes: int, timeout_s: float) -> None:
        deadline_s = self._now + timeout_s
        need_total = port.bytes_read + n_bytes
        self._fast_path(port, n_bytes)
        while port.arrived() < need_total and self._now < deadline_s:
            self._wait(deadline_s, {port.name: need_total})

    @staticmethod
    def _fast_path(port, n_bytes: int) -> None:
        fd = port.serial.fileno()
        end = time.monotonic() + FAST_PATH_S
        while port.in_waiting() < n_bytes:
            left = end - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return
            if port.in_waiting() < n_bytes:
                time.sleep(0.0001)  # part of a reply is in: let the rest land

    def _wait(self, until_s: float, wake_on: dict[str, int]) -> None:
        self._send({"wait": {
            "until_s": until_s, "wake_on": wake_on,
            "written": {n: p.bytes_written for n, p in self._ports.items()}}})
        wake = self._receive("wake")
        self._now = wake["now_s"]
        for name, delivered in wake["delivered"].items():
            self._await_bytes(self._ports[name], delivered)

    def _await_bytes(self, port, delivered: int) -> None:
        """Until all ``delivered`` bytes have arrived; taking them from the OS as they come,
        so a stream longer than the OS's buffer (camera frames) can arrive whole."""
        fd = port.serial.fileno()
        while port.arrived() < delivered:
            ready, _, _ = select.select([fd], [], [], DELIVERY_TIMEOUT_S)
            port.prefetch()
            if not ready:
                raise ClockError(f"lockstep: bytes the master delivered on {port.name} "
                                 f"never arrived")

    def _send(self, obj: dict) -> None:
        try:
            self._sock.sendall((json.dumps(obj) + "\n").encode())
        except OSError as exc:
            raise ClockError(f"lost the time master: {exc.strerror}") from None

    def _receive(self, key: str) -> dict:
        line = self._rfile.readline()
        if not line:
            raise ClockError("the time master closed the connection")
        msg = json.loads(line)
        if key not in msg:
            raise ClockError(f"lockstep: expected {key!r} from the time master, got {line!r}")
        return msg[key]
