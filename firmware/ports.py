"""Serial ports by pyserial URL or device path, with byte counters.

``open_port("/dev/ttyUSB0", 115200)`` works as well for ``/dev/pts/7``, ``loop://`` or
``socket://host:port``. ``Port`` counts the bytes written and read, which the lockstep clock
reports to the time master; drivers use ``read_exactly`` for request/response devices and
``read_available`` for streaming ones.

A clock that owns time (the harness's lockstep clock) sets ``waiter`` on each port in
``bind_ports``: ``read_exactly`` then asks it to wait for input instead of blocking on the
OS, so a reply that takes simulated time arrives in simulated time.
"""

from __future__ import annotations

import serial


class PortError(OSError):
    """A port that cannot be opened or has failed; the message is one clear line."""


class Port:
    def __init__(self, name: str, ser: serial.SerialBase) -> None:
        self.name = name
        self.serial = ser
        self.bytes_written = 0
        self.bytes_read = 0
        self.waiter = None
        """An object with ``wait_for_input(port, n_bytes, timeout_s)``, or None."""
        self._rx = bytearray()  # bytes taken from the OS ahead of the reader (``prefetch``)

    @property
    def url(self) -> str:
        return self.serial.port or ""

    def write(self, data: bytes) -> None:
        try:
            self.serial.write(data)
        except serial.SerialException as exc:
            raise PortError(f"{self.name} port {self.url}: write failed: {exc}") from None
        self.bytes_written += len(data)

    def prefetch(self) -> int:
        """Take what the OS holds into this port's own buffer (so a long stream never fills
        the OS's); returns how many bytes came."""
        try:
            n = self.serial.in_waiting
            data = self.serial.read(n) if n else b""
        except serial.SerialException as exc:
            raise PortError(f"{self.name} port {self.url}: read failed: {exc}") from None
        self._rx += data
        return len(data)

    def arrived(self) -> int:
        """Bytes received since the port opened: read by the caller or waiting."""
        return self.bytes_read + self.in_waiting()

    def read_available(self) -> bytes:
        """Whatever has arrived, without waiting."""
        self.prefetch()
        data = bytes(self._rx)
        self._rx.clear()
        self.bytes_read += len(data)
        return data

    def read_exactly(self, n: int, timeout_s: float) -> bytes:
        """Up to ``n`` bytes, waiting at most ``timeout_s`` in all (fewer on timeout)."""
        if self.waiter is not None:
            self.waiter.wait_for_input(self, n, timeout_s)
            timeout_s = 0
        data = bytes(self._rx[:n])
        del self._rx[:n]
        if len(data) < n:
            if self.serial.timeout != timeout_s:  # a change costs a tcsetattr
                self.serial.timeout = timeout_s
            try:
                data += self.serial.read(n - len(data))
            except serial.SerialException as exc:
                raise PortError(f"{self.name} port {self.url}: read failed: {exc}") from None
        self.bytes_read += len(data)
        return data

    def in_waiting(self) -> int:
        try:
            return len(self._rx) + self.serial.in_waiting
        except serial.SerialException as exc:
            raise PortError(f"{self.name} port {self.url}: read failed: {exc}") from None

    def discard_input(self) -> None:
        """Drop what has arrived unasked (read and counted, so the byte tallies stay true)."""
        self.read_available()

    def close(self) -> None:
        self.serial.close()


def open_port(name: str, url: str, baudrate: int) -> Port:
    try:
        ser = serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=1.0)
    except (serial.SerialException, ValueError, OSError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise PortError(f"cannot open {name} port {url}: {reason}") from None
    return Port(name, ser)
