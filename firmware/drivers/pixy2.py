"""The pan-tilt colour camera driver: a Pixy2 on a serial line, request/response.

Each call writes one request and waits up to ``reply_timeout_s`` for its response; the
``begin_*``/``finish_*`` pairs split a call so requests on two ports can be in flight at once.
Errors (timeouts, bad checksums, error responses) are counted in ``errors``; a call that fails
returns None, and ``get_blocks`` returns None when the camera is busy (no new frame yet).
``post_set_servos`` leaves the servo command's result to be read before the next request
(``posted_ok`` then says how it went), so a loop need not wait for it.
"""

from __future__ import annotations

import struct
from collections import Counter

from agc.firmware.drivers import pixy2_codec as px
from agc.firmware.ports import Port

HEADER_LEN = 6


class PixyCamera:
    def __init__(self, port: Port, reply_timeout_s: float = 0.02) -> None:
        self.port = port
        self.reply_timeout_s = reply_timeout_s
        self.errors: Counter[str] = Counter()
        self._decoder = px.PacketDecoder()
        self._expect = px.RESP_RESULT
        self._posted = False
        self.posted_ok: bool | None = None
        """Whether the camera accepted the last posted command (None: none yet)."""

    def collect_posted(self) -> None:
        """Read the result of a posted command, if one is outstanding."""
        if self._posted:
            self._posted = False
            self.posted_ok = self._finish() is not None

    def _begin(self, request: bytes, expect: int) -> None:
        self.collect_posted()
        self.port.discard_input()
        self._decoder = px.PacketDecoder()
        self.port.write(request)
        self._expect = expect

    def _transact(self, request: bytes, expect: int) -> bytes | None:
        self._begin(request, expect)
        return self._finish()

    def _finish(self) -> bytes | None:
        expect = self._expect
        head = self.port.read_exactly(HEADER_LEN, self.reply_timeout_s)
        body = b""
        if len(head) == HEADER_LEN:
            body = self.port.read_exactly(head[3], self.reply_timeout_s) if head[3] else b""
        packets = self._decoder.feed(head + body)
        if not packets:
            self.errors["bad_checksum" if self._decoder.errors["bad_checksum"] else "timeout"] += 1
            return None
        packet = packets[0]
        if packet.type == px.RESP_ERROR:
            code = struct.unpack("<b", packet.payload[:1])[0] if packet.payload else -1
            self.errors["busy" if code == px.RESULT_BUSY else "error"] += 1
            return None
        if packet.type != expect:
            self.errors["unexpected"] += 1
            return None
        return packet.payload

    def get_version(self) -> px.Version | None:
        payload = self._transact(px.get_version(), px.RESP_VERSION)
        return px.parse_version(payload) if payload and len(payload) >= 16 else None

    def get_resolution(self) -> tuple[int, int] | None:
        payload = self._transact(px.get_resolution(), px.RESP_RESOLUTION)
        return struct.unpack("<HH", payload[:4]) if payload and len(payload) >= 4 else None

    def begin_get_blocks(self, sigmap: int, max_blocks: int = 4) -> None:
        self._begin(px.get_blocks(sigmap, max_blocks), px.RESP_BLOCKS)

    def finish_get_blocks(self) -> list[px.Block] | None:
        payload = self._finish()
        return None if payload is None else px.parse_blocks(payload)

    def get_blocks(self, sigmap: int, max_blocks: int = 4) -> list[px.Block] | None:
        self.begin_get_blocks(sigmap, max_blocks)
        return self.finish_get_blocks()

    def begin_set_servos(self, pan: int, tilt: int) -> None:
        self._begin(px.set_servos(pan, tilt), px.RESP_RESULT)

    def finish_set_servos(self) -> bool:
        return self._finish() is not None

    def post_set_servos(self, pan: int, tilt: int) -> None:
        """Like ``set_servos``, but its result is read later (``collect_posted``)."""
        self.begin_set_servos(pan, tilt)
        self._posted = True

    def set_servos(self, pan: int, tilt: int) -> bool:
        self.begin_set_servos(pan, tilt)
        return self.finish_set_servos()
