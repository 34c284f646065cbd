"""RoboClaw packet serial (Basicmicro), the subset a differential-drive robot needs. No I/O.

Request: ``address, command, data..., CRC16`` (CRC16-CCITT, poly 1021, init 0, MSB first,
over address, command and data; sent big-endian). Multi-byte values are big-endian. Write
commands are answered by one ``FF`` byte; read commands by their data and a CRC16 over the
address, the command and the reply data.

Commands: 14 set serial timeout (tenths of a second; 0 off), 15 read it, 20 reset encoders,
21 read firmware version, 37 drive M1 and M2 with signed speeds (encoder counts per second),
78 read both encoder counters, 79 read both instantaneous speeds.
Not modelled: duty/position/acceleration commands, status and battery reads.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from dataclasses import dataclass

from agc.firmware.errors import FirmwareError

ACK = 0xFF
SET_SERIAL_TIMEOUT = 14
READ_SERIAL_TIMEOUT = 15
RESET_ENCODERS = 20
READ_VERSION = 21
DRIVE_M1M2_SPEED = 37
READ_ENCODERS = 78
READ_SPEEDS = 79

REQUEST_DATA_LEN = {SET_SERIAL_TIMEOUT: 1, READ_SERIAL_TIMEOUT: 0, RESET_ENCODERS: 0,
                    READ_VERSION: 0, DRIVE_M1M2_SPEED: 8, READ_ENCODERS: 0, READ_SPEEDS: 0}
WRITE_COMMANDS = frozenset((SET_SERIAL_TIMEOUT, RESET_ENCODERS, DRIVE_M1M2_SPEED))
REPLY_DATA_LEN = {READ_SERIAL_TIMEOUT: 1, READ_ENCODERS: 8, READ_SPEEDS: 8}
VERSION_MAX_LEN = 48


class RoboClawError(FirmwareError, ValueError):
    pass


def crc16(data: bytes) -> int:
    """CRC16-CCITT as the RoboClaw manual computes it (XMODEM: poly 1021, init 0, no
    reflection): ``b"123456789"`` -> 31C3. The standard library's ``binascii.crc_hqx`` is
    exactly this CRC, in C."""
    return binascii.crc_hqx(data, 0)


def _signed(body: bytes) -> bytes:
    return body + struct.pack(">H", crc16(body))


def encode_request(address: int, command: int, data: bytes = b"") -> bytes:
    return _signed(bytes((address, command)) + data)


def drive_speeds(address: int, m1_cps: int, m2_cps: int) -> bytes:
    return encode_request(address, DRIVE_M1M2_SPEED, struct.pack(">ii", m1_cps, m2_cps))


def set_serial_timeout(address: int, timeout_s: float) -> bytes:
    return encode_request(address, SET_SERIAL_TIMEOUT, bytes((round(timeout_s * 10),)))


def reply_length(command: int) -> int:
    """Bytes of the reply to ``command`` (not the version: its string ends with 0A 00)."""
    if command in WRITE_COMMANDS:
        return 1
    return REPLY_DATA_LEN[command] + 2


def parse_reply(address: int, command: int, reply: bytes) -> bytes:
    """The data of a read reply after checking its CRC; raises ``RoboClawError``."""
    if command in WRITE_COMMANDS:
        if reply != bytes((ACK,)):
            raise RoboClawError(f"command {command}: expected ACK, got {reply.hex() or 'none'}")
        return b""
    if len(reply) < 2:
        raise RoboClawError(f"command {command}: reply of {len(reply)} bytes")
    data, (crc,) = reply[:-2], struct.unpack(">H", reply[-2:])
    if crc16(bytes((address, command)) + data) != crc:
        raise RoboClawError(f"command {command}: bad CRC")
    return data


def parse_encoders(data: bytes) -> tuple[int, int]:
    return struct.unpack(">ii", data)


# -- the device's side (for emulators and test fakes) ----------------------------------------

@dataclass(frozen=True)
class Request:
    address: int
    command: int
    data: bytes


class RequestDecoder:
    """Device-side framing of a host's byte stream into requests. A byte that cannot start a
    known request, or a bad CRC, is dropped and counted (``errors``), and decoding goes on
    from the next byte."""

    def __init__(self, address: int) -> None:
        self.address = address
        self.errors: Counter[str] = Counter()
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Request]:
        self._buf += data
        out = []
        while len(self._buf) >= 2:
            addr, cmd = self._buf[0], self._buf[1]
            if addr != self.address or cmd not in REQUEST_DATA_LEN:
                self.errors["unknown"] += 1
                del self._buf[:1]
                continue
            n = 2 + REQUEST_DATA_LEN[cmd] + 2
            if len(self._buf) < n:
                break
            packet = bytes(self._buf[:n])
            if crc16(packet[:-2]) != struct.unpack(">H", packet[-2:])[0]:
                self.errors["bad_crc"] += 1
                del self._buf[:1]
                continue
            del self._buf[:n]
            out.append(Request(addr, cmd, packet[2:-2]))
        return out


def encode_read_reply(address: int, command: int, data: bytes) -> bytes:
    return data + struct.pack(">H", crc16(bytes((address, command)) + data))


def encode_version_reply(address: int, version: str) -> bytes:
    text = version.encode("ascii")[:VERSION_MAX_LEN - 2] + b"\n\x00"
    return encode_read_reply(address, READ_VERSION, text)
