"""``agc-gs run``: the whole ground station as one fixed-step process.

Every 20 ms: MAVLink from the drone into the drone client; the newest camera frame (if one
came) through detection and the pinhole model to the leader's ground pose; operator clicks to
waypoints anchored on the ground; the leader's telemetry (a waypoint reached advances the
queue); the current waypoint's (d, alpha) to the leader over the radio; the drone client's
set-point to hold the leader under the camera. It runs on the wall clock, or on the
harness's lockstep clock with ``--clock``.

Video: ``harness:PORT`` reads the harness's feed (each frame a 4-byte little-endian length and
a JPEG, on a serial line); anything else is opened with ``cv2.VideoCapture`` (a device, a
file, a network stream). Clicks: ``--clicks PORT`` (lines ``click U V``), or ``--waypoints
FILE`` (lines ``U V`` in pixels, taken against the first frame).
"""

from __future__ import annotations

import argparse
import signal
import struct
import sys

import cv2
import numpy as np

from firmware.clock import CLOCKS, ClockError, make_clock
from firmware.drivers.xbee_radio import RadioError, XBeeRadio
from firmware.ports import Port, PortError, open_port
from firmware.scheduler import Scheduler, Task
from groundstation.detect import LeaderDetector
from groundstation.drone_control import DroneClient
from groundstation.locate import leader_pose
from groundstation.pinhole import CalibrationError, bearing_in_robot_frame, load_calibration
from groundstation.waypoints import WaypointQueue
from link.cliutil import OneLineParser
from link.messages import RobotState, Telemetry, WaypointCommand, WaypointFlags

RATE_HZ = 50.0
BUDGET_S = 0.015


class HarnessVideo:
    """Frames from the harness's feed: ``AGCF``, a 4-byte little-endian length, a JPEG. Joins
    mid-stream by looking for the next ``AGCF`` followed by a plausible JPEG."""

    MAGIC = b"AGCF"
    MAX_FRAME_BYTES = 8 << 20

    def __init__(self, port: Port) -> None:
        self.port, self.buffer, self.frames, self.skipped_bytes = port, bytearray(), 0, 0

    def latest(self) -> np.ndarray | None:
        self.buffer += self.port.read_available()
        newest = None
        while True:
            start = self.buffer.find(self.MAGIC)
            if start < 0:
                keep = len(self.MAGIC) - 1
                self.skipped_bytes += max(0, len(self.buffer) - keep)
                del self.buffer[:max(0, len(self.buffer) - keep)]
                break
            self.skipped_bytes += start
            del self.buffer[:start]
            if len(self.buffer) < 10:
                break
            (n,) = struct.unpack_from("<I", self.buffer, 4)
            if n > self.MAX_FRAME_BYTES or self.buffer[8:10] != b"\xff\xd8":
                del self.buffer[:1]  # not a frame header: look further
                continue
            if len(self.buffer) < 8 + n:
                break
            newest = bytes(self.buffer[8:8 + n])
            del self.buffer[:8 + n]
        if newest is None:
            return None
        self.frames += 1
        return cv2.imdecode(np.frombuffer(newest, np.uint8), cv2.IMREAD_COLOR)


class GroundStation:
    def __init__(self, args, cal, radio: XBeeRadio, mavlink: Port, video, clicks: Port | None,
                 tlog) -> None:
        self.args, self.cal, self.radio, self.mavlink = args, cal, radio, mavlink
        self.video, self.clicks = video, clicks
        self.client = DroneClient(altitude_m=args.altitude, tlog=tlog)
        self.detector = LeaderDetector()
        self.queue = WaypointQueue()
        self.leader: tuple[float, float, float] | None = None
        self._click_buffer = b""
        self._seq = 0

    def tick(self, now_s: float) -> None:
        self.client.receive(self.mavlink.read_available())
        frame = self.video.latest()
        if frame is not None:
            self._see(frame)
        self._read_clicks()
        for rec in self.radio.poll():
            m = rec.message
            if isinstance(m, Telemetry) and m.robot_id == 0 and m.state & \
                    RobotState.WAYPOINT_REACHED:
                self.queue.mark_reached(m.waypoint_id)
        self._command_leader(now_s)
        offset = None
        if self.leader is not None and self.client.local is not None:
            north, east, _ = self.client.local
            offset = (self.leader[0] - east, self.leader[1] - north)
        self.client.step(now_s, offset)
        out = self.client.take_output()
        if out:
            self.mavlink.write(out)

    def _see(self, frame) -> None:
        c = self.client
        if c.local is None:
            return
        sighting = self.detector.detect(frame)
        if sighting is None:
            self.leader = None
            return
        self.leader = leader_pose(self.cal, sighting, c.local[1], c.local[0], -c.local[2],
                                  c.yaw_rad)

    def _read_clicks(self) -> None:
        if self.clicks is None or self.client.local is None:
            return
        self._click_buffer += self.clicks.read_available()
        while b"\n" in self._click_buffer:
            line, self._click_buffer = self._click_buffer.split(b"\n", 1)
            parts = line.split()
            if len(parts) == 3 and parts[0] == b"click":
                c = self.client
                self.queue.add_pixel(self.cal, float(parts[1]), float(parts[2]), c.local[1],
                                     c.local[0], -c.local[2], c.yaw_rad)

    def _command_leader(self, now_s: float) -> None:
        """The current waypoint's (d, alpha); when the queue is done, the last one again (the
        leader stays stopped there rather than stopping on its link-loss watchdog)."""
        if self.leader is None:
            return
        last = self.queue.reached[-1] if self.queue.reached else None
        wp = self.queue.current or last
        if wp is None:
            return
        wid, (d, alpha) = wp.id, bearing_in_robot_frame(self.leader[:2], self.leader[2],
                                                        (wp.x_m, wp.y_m))
        self._seq = (self._seq + 1) & 0xFFFF
        flags = WaypointFlags.LAST if len(self.queue.pending) <= 1 else WaypointFlags.NONE
        self.radio.send(self.args.leader, WaypointCommand(self._seq, int(now_s * 1000) &
                                                          0xFFFFFFFF, wid, flags, d, alpha))


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="agc-gs run", description="The whole ground station as one "
                      "fixed-step process: radio, drone over MAVLink, video, waypoints.")
    p.add_argument("--radio", required=True, metavar="PORT")
    p.add_argument("--mavlink", required=True, metavar="PORT",
                   help="the drone's telemetry serial line (device path or pyserial URL)")
    p.add_argument("--video", required=True, metavar="SOURCE",
                   help="harness:PORT, or a device/file/URL for cv2.VideoCapture")
    p.add_argument("--calib", required=True, metavar="FILE")
    p.add_argument("--altitude", type=float, default=4.0, metavar="M")
    p.add_argument("--clicks", metavar="PORT", help="operator clicks, lines 'click U V'")
    p.add_argument("--leader", type=lambda t: int(t, 0), default=0x0010, metavar="ADDR16")
    p.add_argument("--tlog", default="groundstation.tlog", metavar="FILE")
    p.add_argument("--clock", default="wall", help=f"{', '.join(sorted(CLOCKS))}")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cal = load_calibration(args.calib)
        clock = make_clock(args.clock)
        ports = {"radio": open_port("radio", args.radio, 115200),
                 "mavlink": open_port("mavlink", args.mavlink, 57600)}
        if args.clicks:
            ports["clicks"] = open_port("clicks", args.clicks, 115200)
        if not args.video.startswith("harness:"):
            raise ValueError("only the harness's video feed (harness:PORT) is wired in so far")
        ports["video"] = open_port("video", args.video.removeprefix("harness:"), 115200)
        clock.bind_ports(ports)
        radio = XBeeRadio(ports["radio"])
        radio.configure({"RN": 3})
    except (CalibrationError, PortError, ClockError, RadioError, ValueError) as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 2
    tlog = open(args.tlog, "wb")  # noqa: SIM115 - open for the process's life
    station = GroundStation(args, cal, radio, ports["mavlink"], HarnessVideo(ports["video"]),
                            ports.get("clicks"), tlog.write)
    stop = {"flag": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    print(f"agc-gs: running; radio {args.radio}, MAVLink {args.mavlink}, video {args.video}",
          file=sys.stderr, flush=True)
    scheduler = Scheduler(clock, [Task("station", RATE_HZ, BUDGET_S, station.tick)], RATE_HZ)
    try:
        scheduler.run(lambda: stop["flag"])
    except (PortError, ClockError) as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 1
    finally:
        tlog.close()
    print(f"agc-gs: stopped; frames {station.video.frames}, waypoints reached "
          f"{len(station.queue.reached)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
