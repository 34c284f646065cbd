"""Transports for the emulated autopilot: UDP as SITL and telemetry bridges do, or a pty
serial line standing in for a telemetry radio.

``udpout:HOST:PORT``: the vehicle sends first, to the ground station's port (which listens
with ``udpin:``), from an ephemeral port of its own where the replies come back.
``pty``: a pty pair; the ground station opens the printed slave path as a serial port.
"""

from __future__ import annotations

import contextlib
import socket

from agc.hil.pty import PtyPort


class LinkError(ValueError):
    pass


class UdpOut:
    def __init__(self, host: str, port: int) -> None:
        self.dest = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self.description = f"udpout:{host}:{port}"

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        if data:
            # nobody listening yet: dropped, as a radio link would
            with contextlib.suppress(ConnectionRefusedError, BlockingIOError):
                self.sock.sendto(data, self.dest)

    def receive(self) -> bytes:
        try:
            data, _ = self.sock.recvfrom(65536)
            return data
        except (BlockingIOError, ConnectionRefusedError):
            return b""

    def close(self) -> None:
        self.sock.close()


class PtyLink:
    def __init__(self) -> None:
        self.pty = PtyPort()
        self.description = self.pty.path

    def fileno(self) -> int:
        return self.pty.master_fd

    def send(self, data: bytes) -> None:
        if data:
            self.pty.write(data)

    def receive(self) -> bytes:
        return self.pty.read()

    def close(self) -> None:
        self.pty.close()


def open_link(url: str) -> UdpOut | PtyLink:
    if url == "pty":
        return PtyLink()
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udpout" or not host or not port.isdigit():
        raise LinkError(f"expected udpout:HOST:PORT or pty, got {url!r}")
    return UdpOut(host, int(port))
