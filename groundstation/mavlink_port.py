"""The drone's MAVLink line: a serial port (a telemetry radio; device path or pyserial URL) or
UDP, named as MAVProxy and pymavlink name them.

``udpin:HOST:PORT`` (or ``udp:HOST:PORT``): listen there; replies go to whoever sent last
(SITL, ``agc-hil copter --mavlink udpout:...`` or a telemetry bridge sends first).
``udpout:HOST:PORT``: send there from an ephemeral port; replies come back to it.
Both give ``read_available()`` and ``write()`` like ``agc.firmware.ports.Port``.
"""

from __future__ import annotations

import contextlib
import socket

from agc.firmware.ports import Port, PortError, open_port

UDP_SCHEMES = ("udpin", "udp", "udpout")


class UdpMavlink:
    def __init__(self, url: str) -> None:
        scheme, _, rest = url.partition(":")
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit():
            raise PortError(f"mavlink: expected {scheme}:HOST:PORT, got {url!r}")
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peer: tuple[str, int] | None = None
        try:
            if scheme == "udpout":
                self.peer = (host, int(port))
                self.sock.bind(("0.0.0.0", 0))
            else:
                self.sock.bind((host, int(port)))
        except OSError as exc:
            self.sock.close()
            raise PortError(f"mavlink {url}: {exc.strerror}") from None
        self.bytes_read = self.bytes_written = 0

    def read_available(self) -> bytes:
        data = bytearray()
        while True:
            try:
                chunk, sender = self.sock.recvfrom(65536)
            except (BlockingIOError, ConnectionRefusedError):
                break
            data += chunk
            if not self.url.startswith("udpout"):
                self.peer = sender
        self.bytes_read += len(data)
        return bytes(data)

    def write(self, data: bytes) -> None:
        if not data or self.peer is None:
            return  # nobody has spoken yet: nowhere to send (as MAVProxy's udpin)
        with contextlib.suppress(BlockingIOError, ConnectionRefusedError):
            self.sock.sendto(data, self.peer)
            self.bytes_written += len(data)

    def close(self) -> None:
        self.sock.close()


def is_udp(url: str) -> bool:
    return url.partition(":")[0] in UDP_SCHEMES and "://" not in url


def open_mavlink(url: str, baud: int = 57600) -> Port | UdpMavlink:
    return UdpMavlink(url) if is_udp(url) else open_port("mavlink", url, baud)
