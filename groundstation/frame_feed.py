"""The harness's video feed format: what ``agc-gs run --video harness:PORT`` reads.

Two kinds of record on the serial line, each found by its 4-byte tag (a reader that joins
mid-stream resyncs on it):
- ``AGCF`` | u32 length | a JPEG: a whole compressed frame, as a camera would send it
  (real-time runs, and any run where the feed must stand for a real link).
- ``AGCR`` | u16 path length | path | u32 slot | u16 width | u16 height | u32 sequence:
  a raw BGR frame the harness has put in slot ``slot`` of a frame ring, a file of
  ``RING_SLOTS`` frames that both ends map (``FrameRing``, ``RingReader``). In lockstep both
  ends are ours and time stands still while the station reads, so the JPEG round trip
  (about 2 ms a frame: encode in the world, decode in the station) buys nothing there.
A slot is written again only ``RING_SLOTS`` frames later: in lockstep the station has read it
long before (it reads its port every tick); a reader on the wall clock should use ``AGCF``.
All integers little-endian.
"""

from __future__ import annotations

import mmap
import os
import struct
import tempfile
from pathlib import Path

import numpy as np

JPEG_TAG = b"AGCF"
RAW_TAG = b"AGCR"
RING_SLOTS = 4
_RAW_TAIL = struct.Struct("<IHHI")


def jpeg_record(jpeg: bytes) -> bytes:
    return JPEG_TAG + struct.pack("<I", len(jpeg)) + jpeg


def raw_record(path: str, slot: int, width: int, height: int, seq: int) -> bytes:
    name = path.encode()
    return RAW_TAG + struct.pack("<H", len(name)) + name + _RAW_TAIL.pack(slot, width, height,
                                                                          seq)


MAX_PATH_BYTES = 1024
MAX_SIDE_PX = 8192


def parse_raw_record(buf: bytes | bytearray, start: int) -> tuple[int, tuple] | None:
    """At ``buf[start]`` (an ``AGCR`` tag): (record length, (path, slot, width, height, seq)),
    or None if the record is not all there yet. Raises ValueError for bytes that cannot be
    a record (a reader then looks further: the tag was part of something else)."""
    if len(buf) < start + 6:
        return None
    (n,) = struct.unpack_from("<H", buf, start + 4)
    if not 1 <= n <= MAX_PATH_BYTES:
        raise ValueError("not a raw-frame record: path length")
    end = start + 6 + n + _RAW_TAIL.size
    if len(buf) < end:
        return None
    try:
        path = bytes(buf[start + 6:start + 6 + n]).decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("not a raw-frame record: path") from None
    slot, width, height, seq = _RAW_TAIL.unpack_from(buf, start + 6 + n)
    if not path.startswith("/") or slot >= RING_SLOTS or not (
            1 <= width <= MAX_SIDE_PX and 1 <= height <= MAX_SIDE_PX):
        raise ValueError("not a raw-frame record: fields")
    return end - start, (path, slot, width, height, seq)


class FrameRing:
    """The writer's side: a file of ``RING_SLOTS`` frames of one size, in shared memory
    (``/dev/shm`` where there is one), removed by ``close``."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.frame_bytes = width * height * 3
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
        fd, self.path = tempfile.mkstemp(prefix="agc-frames-", suffix=".ring", dir=folder)
        os.ftruncate(fd, self.frame_bytes * RING_SLOTS)
        self._map = mmap.mmap(fd, self.frame_bytes * RING_SLOTS)
        os.close(fd)
        self.seq = 0

    def put(self, frame: np.ndarray) -> bytes:
        """Copy ``frame`` (height x width x 3, uint8) into the next slot; returns the record
        that announces it."""
        slot = self.seq % RING_SLOTS
        off = slot * self.frame_bytes
        self._map[off:off + self.frame_bytes] = np.ascontiguousarray(frame, np.uint8).data
        self.seq += 1
        return raw_record(self.path, slot, self.width, self.height, self.seq)

    def close(self) -> None:
        self._map.close()
        Path(self.path).unlink(missing_ok=True)


class RingReader:
    """The reader's side: maps each ring it is told of, once."""

    def __init__(self) -> None:
        self._maps: dict[str, mmap.mmap] = {}

    def frame(self, path: str, slot: int, width: int, height: int) -> np.ndarray | None:
        """A copy of the frame in ``slot`` (None if the ring cannot be read)."""
        size = width * height * 3
        m = self._maps.get(path)
        if m is None:
            try:
                with open(path, "rb") as f:
                    m = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            except (OSError, ValueError):
                return None
            self._maps[path] = m
        if slot >= RING_SLOTS or (slot + 1) * size > len(m):
            return None
        return np.frombuffer(m, np.uint8, size, slot * size).reshape(height, width, 3).copy()

    def close(self) -> None:
        for m in self._maps.values():
            m.close()
        self._maps.clear()
