"""In-process device fakes for driver tests: each answers from the device's side with the
same codec the driver uses, through a serial-like object the driver's ``Port`` wraps."""

from __future__ import annotations

import struct

from agc.firmware.drivers import pixy2_codec as px
from agc.firmware.drivers import roboclaw_codec as rc
from agc.firmware.ports import Port


class FakeSerial:
    """Bytes written go to ``device.handle``; its answer is what the next reads return."""

    def __init__(self, device) -> None:
        self.device = device
        self.rx = bytearray()
        self.timeout = 0.0
        self.port = f"fake://{type(device).__name__}"

    def write(self, data: bytes) -> int:
        self.rx += self.device.handle(bytes(data))
        return len(data)

    @property
    def in_waiting(self) -> int:
        return len(self.rx)

    def read(self, n: int) -> bytes:
        out = bytes(self.rx[:n])
        del self.rx[:n]
        return out

    def reset_input_buffer(self) -> None:
        self.rx.clear()

    def close(self) -> None:
        pass


def port_for(device, name: str = "dev") -> Port:
    return Port(name, FakeSerial(device))


class FakeRoboClaw:
    def __init__(self, address: int = 0x80) -> None:
        self.decoder = rc.RequestDecoder(address)
        self.address = address
        self.speeds = (0, 0)
        self.encoders = (0, 0)
        self.serial_timeout_tenths = 0
        self.corrupt_next = False

    def handle(self, data: bytes) -> bytes:
        out = b""
        for req in self.decoder.feed(data):
            out += self._answer(req)
        if self.corrupt_next and out:
            self.corrupt_next = False
            out = out[:-1] + bytes((out[-1] ^ 1,))
        return out

    def _answer(self, req: rc.Request) -> bytes:
        a = self.address
        if req.command == rc.DRIVE_M1M2_SPEED:
            self.speeds = struct.unpack(">ii", req.data)
        elif req.command == rc.SET_SERIAL_TIMEOUT:
            self.serial_timeout_tenths = req.data[0]
        elif req.command == rc.RESET_ENCODERS:
            self.encoders = (0, 0)
        elif req.command == rc.READ_ENCODERS:
            return rc.encode_read_reply(a, req.command, struct.pack(">ii", *self.encoders))
        elif req.command == rc.READ_SPEEDS:
            return rc.encode_read_reply(a, req.command, struct.pack(">ii", *self.speeds))
        elif req.command == rc.READ_SERIAL_TIMEOUT:
            return rc.encode_read_reply(a, req.command, bytes((self.serial_timeout_tenths,)))
        elif req.command == rc.READ_VERSION:
            return rc.encode_version_reply(a, "USB Roboclaw 2x7a v4.1.34")
        return bytes((rc.ACK,))


class FakePixy:
    def __init__(self) -> None:
        self.decoder = px.PacketDecoder()
        self.blocks: list[px.Block] = []
        self.servos = (500, 500)
        self.busy = False

    def handle(self, data: bytes) -> bytes:
        out = b""
        for p in self.decoder.feed(data):
            if p.type == px.REQ_VERSION:
                out += px.encode_response(px.RESP_VERSION, px.encode_version(
                    px.Version(0x2201, 3, 0, 18, "general")))
            elif p.type == px.REQ_RESOLUTION:
                out += px.encode_response(px.RESP_RESOLUTION, struct.pack("<HH", 316, 208))
            elif p.type == px.REQ_SERVOS:
                self.servos = struct.unpack("<HH", p.payload)
                out += px.encode_response(px.RESP_RESULT, struct.pack("<i", 0))
            elif p.type == px.REQ_BLOCKS and self.busy:
                out += px.encode_response(px.RESP_ERROR, struct.pack("<b", px.RESULT_BUSY))
            elif p.type == px.REQ_BLOCKS:
                sigmap, max_blocks = p.payload
                chosen = [b for b in self.blocks if sigmap & (1 << (b.signature - 1))]
                out += px.encode_response(px.RESP_BLOCKS, px.encode_blocks(chosen[:max_blocks]))
        return out
