"""``agc-gs run``: the whole ground station as one fixed-step process.

Every 20 ms: MAVLink from the drone into the drone client; the newest camera frame (if one
came) through detection and the pinhole model to the leader's ground pose; operator clicks to
waypoints anchored on the ground; the leader's telemetry (a waypoint reached advances the
queue); the current waypoint's (d, alpha) to the leader over the radio; the drone client's
set-point to hold the leader under the camera. It runs on the wall clock, or on the
harness's lockstep clock with ``--clock``.

Video: ``harness:PORT`` (the harness's feed) or any ``cv2.VideoCapture`` source
(``groundstation/video.py``). MAVLink: a serial line, or ``udpin:``/``udpout:`` URLs
(``groundstation/mavlink_port.py``). Waypoints (``groundstation/operator_input.py``): the
harness's ``--clicks PORT`` (taken at once), and ``--waypoints FILE`` or ``--waypoints -``
(standard input, typed while running), taken once the drone holds over the leader and has
seen it.
"""

from __future__ import annotations

import argparse
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass

from agc.firmware.cliutil import OneLineParser
from agc.firmware.clock import CLOCKS, ClockError, make_clock
from agc.firmware.drivers.xbee_radio import RadioError, XBeeRadio
from agc.firmware.ports import Port, PortError, open_port
from agc.firmware.scheduler import Scheduler, Task
from agc.firmware.security import SecurityError, load_keys, refuse_simulation_keys
from agc.groundstation import mavlink_signing, signing
from agc.groundstation.console import Console
from agc.groundstation.counter_file import CounterError
from agc.groundstation.desk import Desk
from agc.groundstation.detect import LeaderDetector
from agc.groundstation.drone_control import DroneClient, Phase
from agc.groundstation.locate import leader_pose
from agc.groundstation.mavlink_port import is_udp, open_mavlink
from agc.groundstation.operator_input import (
    InputError,
    PixelWaypoint,
    StartFrameWaypoint,
    parse_line,
    start_frame_to_ground,
)
from agc.groundstation.pinhole import CalibrationError, bearing_in_robot_frame, load_calibration
from agc.groundstation.site_map import SiteError, SiteMap, load_site
from agc.groundstation.video import VideoError, open_video
from agc.groundstation.waypoints import WaypointQueue
from agc.groundstation.web import UiError, WebUi, is_loopback, parse_listen
from agc.link.messages import RobotState, Telemetry, WaypointCommand, WaypointFlags

RATE_HZ = 50.0
BUDGET_S = 0.015

Entry = PixelWaypoint | StartFrameWaypoint


class GroundStation:
    def __init__(self, args, cal, radio: XBeeRadio, mavlink, video, clicks: Port | None,
                 client: DroneClient, planned: list[Entry] | None = None,
                 typed: queue.Queue | None = None) -> None:
        """``planned``: waypoints from a file; ``typed``: lines from standard input. Both wait
        until the drone holds over the leader and has seen it (``ready``)."""
        self.console: Console | None = None
        """The operator's interface, when there is one (``--ui``)."""
        self.args, self.cal, self.radio, self.mavlink = args, cal, radio, mavlink
        self.video, self.clicks, self.client = video, clicks, client
        self._problem_shown: str | None = None
        self.detector = LeaderDetector()
        self.queue = WaypointQueue()
        self.leader: tuple[float, float, float] | None = None
        self.leader_start: tuple[float, float, float] | None = None
        self.waiting: list[Entry] = list(planned or [])
        self.typed = typed
        self.input_errors = 0
        self._click_buffer = b""
        self._seq = 0

    @property
    def ready(self) -> bool:
        return self.client.phase == Phase.HOLDING and self.leader_start is not None

    def tick(self, now_s: float) -> None:
        self.client.receive(self.mavlink.read_available())
        frame = self.video.latest()
        if frame is not None:
            self._see(frame)
            if self.console is not None:
                self.console.on_frame(now_s, frame, self.video.last_jpeg)
        self._read_clicks()
        self._take_waypoints()
        for rec in self.radio.poll():
            m = rec.message
            if not isinstance(m, Telemetry):
                continue
            if m.robot_id == 0 and m.state & RobotState.WAYPOINT_REACHED:
                self.queue.mark_reached(m.waypoint_id)
            if self.console is not None:
                self.console.on_telemetry(now_s, m, rec.rssi_dbm)
        if self.console is not None:
            self.console.tick(now_s)
        self._command_leader(now_s)
        offset = None
        if self.leader is not None and self.client.local is not None and not (
                self.console is not None and self.console.holding_drone):
            north, east, _ = self.client.local
            offset = (self.leader[0] - east, self.leader[1] - north)
        self.client.step(now_s, offset)
        if self.client.problem != self._problem_shown:
            self._problem_shown = self.client.problem
            print(f"agc-gs: drone link: {self.client.problem or 'fine again'}", file=sys.stderr,
                  flush=True)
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
        if self.leader_start is None and c.phase == Phase.HOLDING:
            self.leader_start = self.leader

    def add(self, entry: Entry) -> None:
        """One operator waypoint, anchored to the ground now."""
        c = self.client
        if isinstance(entry, PixelWaypoint):
            self.queue.add_pixel(self.cal, entry.u_px, entry.v_px, c.local[1], c.local[0],
                                 -c.local[2], c.yaw_rad)
        else:
            x, y = start_frame_to_ground(self.leader_start[:2], self.leader_start[2], entry)
            self.queue.add_ground(x, y)

    def _read_clicks(self) -> None:
        """The harness's operator clicks on the current image: taken as they come."""
        if self.clicks is None or self.client.local is None:
            return
        self._click_buffer += self.clicks.read_available()
        while b"\n" in self._click_buffer:
            line, self._click_buffer = self._click_buffer.split(b"\n", 1)
            self._take_line(line.decode("utf-8", "replace"), at_once=True)

    def _take_line(self, line: str, at_once: bool) -> None:
        try:
            entry = parse_line(line)
        except InputError as exc:
            self.input_errors += 1
            print(f"agc-gs: ignored: {exc}", file=sys.stderr, flush=True)
            return
        if entry is None:
            return
        if at_once and isinstance(entry, PixelWaypoint):
            self.add(entry)
        else:
            self.waiting.append(entry)

    def _take_waypoints(self) -> None:
        while self.typed is not None and not self.typed.empty():
            self._take_line(self.typed.get_nowait(), at_once=False)
        if self.waiting and self.ready:
            for entry in self.waiting:
                self.add(entry)
                wp = self.queue.pending[-1]
                print(f"agc-gs: waypoint {wp.id} at ({wp.x_m:.2f}, {wp.y_m:.2f}) m",
                      file=sys.stderr, flush=True)
            self.waiting.clear()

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
        if self.console is not None and not self.console.s.running:
            flags |= WaypointFlags.HOLD
        self.radio.send(self.args.leader, WaypointCommand(self._seq, int(now_s * 1000) &
                                                          0xFFFFFFFF, wid, flags, d, alpha))


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="agc-gs run", description="The whole ground station as one "
                      "fixed-step process: radio, drone over MAVLink, video, waypoints.")
    p.add_argument("--radio", required=True, metavar="PORT", help="XBee in API mode 2")
    p.add_argument("--mavlink", required=True, metavar="URL",
                   help="the drone: a serial line (device path or pyserial URL), "
                        "udpin:HOST:PORT (listen; e.g. udpin:0.0.0.0:14550) or udpout:HOST:PORT")
    p.add_argument("--video", required=True, metavar="SOURCE",
                   help="harness:PORT, or a device index, file or URL for cv2.VideoCapture")
    p.add_argument("--calib", required=True, metavar="FILE",
                   help="the drone camera's OpenCV calibration (YAML)")
    p.add_argument("--altitude", type=float, default=4.0, metavar="M",
                   help="take-off and hold altitude, metres (default 4)")
    p.add_argument("--waypoints", metavar="FILE",
                   help="waypoints, one per line: 'U V' pixels or 'm X Y' metres ahead/left of "
                        "the leader's start; '-' reads them from standard input as typed")
    p.add_argument("--clicks", metavar="PORT", help="operator clicks, lines 'click U V'")
    p.add_argument("--leader", type=lambda t: int(t, 0), default=0x0010, metavar="ADDR16")
    p.add_argument("--tlog", default="groundstation.tlog", metavar="FILE",
                   help="every MAVLink packet, in pymavlink's tlog format")
    p.add_argument("--ui", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="serve the operator's web page there (default 127.0.0.1:8080, "
                        "loopback only; port 0 picks a free one)")
    p.add_argument("--no-ui", action="store_true", help="no web page")
    p.add_argument("--site", metavar="FILE",
                   help="the site map ([site] extent_m and obstacles, TOML): waypoints off "
                        "the ground or on an obstacle are refused")
    p.add_argument("--follower", action="append", default=[], metavar="ID=ADDR16",
                   help="a follower the page may send formation changes to, e.g. 1=0x0011 "
                        "(repeat for each)")
    p.add_argument("--mavlink-key", metavar="FILE",
                   help="sign the MAVLink link with this key (a key file as agc-gs keygen "
                        "writes; the drone must hold the same key); unsigned without it")
    p.add_argument("--clock", default="wall", help=f"{', '.join(sorted(CLOCKS))}")
    signing.add_arguments(p)
    return p


def parse_followers(items: list[str]) -> dict[int, int]:
    out = {}
    for item in items:
        rid, _, addr = item.partition("=")
        try:
            out[int(rid)] = int(addr, 0)
        except ValueError:
            raise ValueError(f"--follower: expected ID=ADDR16 like 1=0x0011, got {item!r}") \
                from None
    return out


def read_waypoint_file(path: str) -> list[Entry]:
    try:
        lines = open(path, encoding="utf-8").read().splitlines()  # noqa: SIM115
    except OSError as exc:
        raise InputError(f"--waypoints {path}: {exc.strerror}") from None
    entries = []
    for number, line in enumerate(lines, 1):
        try:
            entry = parse_line(line)
        except InputError as exc:
            raise InputError(f"{path}:{number}: {exc}") from None
        if entry is not None:
            entries.append(entry)
    return entries


def _stdin_lines() -> queue.Queue:
    lines: queue.Queue = queue.Queue()

    def read() -> None:
        for line in sys.stdin:
            lines.put(line)

    threading.Thread(target=read, name="stdin", daemon=True).start()
    return lines


@dataclass
class Opened:
    cal: object
    planned: list
    clock: object
    ports: dict
    mavlink: object
    video: object
    radio: XBeeRadio
    mavlink_secret: bytes | None
    epoch_at_zero_s: float
    """Unix time at the clock's zero: the wall's, or the lockstep harness's fixed date."""
    ui: tuple | None


def _open(args) -> Opened:
    """Everything the station needs, or an error the user can act on (one line)."""
    if args.altitude <= 0:
        raise ValueError(f"--altitude must be > 0 m, got {args.altitude}")
    key = signing.team_key(args, args.clock)
    followers = parse_followers(args.follower)
    listen = None if args.no_ui else parse_listen(args.ui)
    site = load_site(args.site) if args.site else SiteMap()
    mavlink_secret = None
    if args.mavlink_key:
        mavlink_keys = load_keys(args.mavlink_key)
        refuse_simulation_keys(mavlink_keys, args.mavlink_key, args.clock)
        mavlink_secret = mavlink_keys[0].secret
    cal = load_calibration(args.calib)
    planned = read_waypoint_file(args.waypoints) if args.waypoints not in (None, "-") else []
    clock = make_clock(args.clock)
    epoch = mavlink_signing.SIM_EPOCH_S if args.clock != "wall" else time.time() - clock.now_s()
    ports = {"radio": open_port("radio", args.radio, 115200)}
    mavlink = open_mavlink(args.mavlink)
    if not is_udp(args.mavlink):
        ports["mavlink"] = mavlink
    if args.clicks:
        ports["clicks"] = open_port("clicks", args.clicks, 115200)

    def serial_video(path: str) -> Port:
        ports["video"] = open_port("video", path, 115200)
        return ports["video"]

    video = open_video(args.video, serial_video, threaded=args.clock == "wall")
    clock.bind_ports(ports)
    radio = XBeeRadio(ports["radio"])
    radio.configure({"RN": 3})
    radio.sealer = signing.sealer(key, args, radio)
    ui = None
    if listen is not None:
        desk = Desk()
        ui = (desk, site, followers, WebUi(desk, cal.width_px, cal.height_px).start(*listen),
              listen[0])
    return Opened(cal, planned, clock, ports, mavlink, video, radio, mavlink_secret, epoch, ui)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        o = _open(args)
    except (CalibrationError, PortError, ClockError, RadioError, VideoError, InputError,
            SiteError, UiError, SecurityError, CounterError, ValueError) as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 2
    tlog = open(args.tlog, "wb")  # noqa: SIM115 - open for the process's life
    client = DroneClient(altitude_m=args.altitude, tlog=tlog.write,
                         signing_key=o.mavlink_secret, epoch_at_zero_s=o.epoch_at_zero_s)
    station = GroundStation(args, o.cal, o.radio, o.mavlink, o.video, o.ports.get("clicks"),
                            client, o.planned,
                            _stdin_lines() if args.waypoints == "-" else None)
    video, clock = o.video, o.clock
    if o.ui is not None:
        desk, site, followers, url, host = o.ui
        station.console = Console(station, desk, site, followers,
                                  leader_addr16=args.leader)
        print(f"agc-gs: operator's page at {url}", file=sys.stderr, flush=True)
        if not is_loopback(host):
            print(f"agc-gs: warning: the page listens on {host}: anyone who can reach this "
                  "machine can command the robots", file=sys.stderr, flush=True)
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
        video.close()
    print(f"agc-gs: stopped; frames {station.video.frames} (received "
          f"{station.video.received}), drone {station.client.phase.value}, waypoints reached "
          f"{len(station.queue.reached)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
