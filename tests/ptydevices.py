"""Fake devices served on pty pairs from a thread, so a firmware process can open them."""

from __future__ import annotations

import select
import threading

from agc.hil.pty import PtyPort


class PtyDeviceServer:
    """Serves each fake (an object with ``handle(bytes) -> bytes``) on its own pty."""

    def __init__(self, **devices) -> None:
        self.devices = devices
        self.ports = {name: PtyPort() for name in devices}
        self.on_request = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def path(self, name: str) -> str:
        return self.ports[name].path

    def _serve(self) -> None:
        by_fd = {p.master_fd: n for n, p in self.ports.items()}
        while not self._stop.is_set():
            ready, _, _ = select.select(list(by_fd), [], [], 0.05)
            for fd in ready:
                name = by_fd[fd]
                data = self.ports[name].read()
                if data:
                    answer = self.devices[name].handle(data)
                    if answer:
                        self.ports[name].write(answer)
                    self.on_request.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for port in self.ports.values():
            port.close()
