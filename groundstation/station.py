"""``agc-gs run``: the whole ground station as one fixed-step process.

Every 20 ms: MAVLink from the drone into the drone client; the newest camera frame (if one
came) through detection and the pinhole model to the leader's ground pose; operator clicks to
waypoints anchored on the ground; the leader's telemetry (a waypoint reached advances the
queue); the current waypoint's (d, alpha) to the leader over the radio; the drone client's
set-point to hold the leader under the camera. It runs on the wall clock, or on the
harness's lockstep clock with ``--clock``.

Video: ``harness:PORT`` (the harness's feed) or any ``cv2.VideoCapture`` source
(``groundstation/video.py``). MAVLink: a serial line, or ``udpin:``/``udpout:``/``tcp:``/
``tcpin:`` URLs (``groundstation/mavlink_port.py``). Waypoints come from the operator's page
(``console.py``), the harness's ``--clicks PORT`` (taken at once), and ``--waypoints FILE`` or
``--waypoints -`` (standard input, typed while running; taken once the drone holds over the
leader and has seen it; ``line_sources.py``); every one goes through ``GroundStation.place``,
which anchors it and applies the ``--site`` map's refusals, page or no page.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2

from agc.firmware.cliutil import ADDR16, OneLineParser, integer, number
from agc.firmware.clock import CLOCKS, Clock, make_clock
from agc.firmware.drivers.xbee_radio import XBeeRadio
from agc.firmware.ports import Port, PortError, open_port
from agc.firmware.scheduler import Scheduler, Task
from agc.firmware.security import load_keys, refuse_simulation_keys
from agc.groundstation import mavlink_signing, signing, telemetry_auth
from agc.groundstation.detect import LeaderDetector
from agc.groundstation.drone_control import DroneClient, Phase
from agc.groundstation.errors import GroundStationError
from agc.groundstation.line_sources import Given, LineSources, read_waypoint_file, stdin_lines
from agc.groundstation.locate import leader_pose
from agc.groundstation.mavlink_port import (
    MavlinkLine,
    describe,
    open_mavlink,
    parse_address,
    scheme_of,
)
from agc.groundstation.page.console import Console
from agc.groundstation.page.desk import Desk
from agc.groundstation.page.page_options import add_arguments as add_page_arguments
from agc.groundstation.page.page_options import page_security
from agc.groundstation.page.web import WebUi, parse_listen
from agc.groundstation.pinhole import Calibration, load_calibration
from agc.groundstation.saved_state import Keeper, SavedState
from agc.groundstation.saved_state import load as load_state
from agc.groundstation.site_map import SiteMap, load_site
from agc.groundstation.video import VideoSource, open_video
from agc.groundstation.waypoints import (
    DronePose,
    Entry,
    GroundPoint,
    Waypoint,
    WaypointQueue,
    WaypointRefused,
    anchor,
)
from agc.link import messages
from agc.link.errors import AgcError
from agc.link.messages import RobotState, Telemetry, WaypointCommand, WaypointFlags

RATE_HZ = 50.0
BUDGET_S = 0.015
ALTITUDE_M = (2.0, 120.0)
MAX_IN_FLIGHT = 2
"""Commands to the leader its radio may hold at once. Past that a period's command is held
back (the next period's, from a fresher image, goes instead): a radio that cannot reach the
leader (a blackout) takes all its retries on each frame, and commands sent faster than they
fail would queue in it and reach the leader late (the soak measured 260-290 ms old ones
after a 2 s blackout)."""
STATUS_TIMEOUT_S = 1.0
"""After this long held back, the radio's missing statuses are taken as lost on the serial
line and the commands go again."""
"""Take-off and hold altitude, as a scenario's ``[ground_station] altitude_m``."""


class TlogError(GroundStationError, OSError):
    """The ``--tlog`` file cannot be written."""


class OperatorConsole(Protocol):
    """What the station asks of the operator's interface (``console.Console``), and all it
    asks: it hands over what it learned, lets the console act once a tick, and reads two
    answers back."""

    @property
    def holding_drone(self) -> bool:
        """The drone must hover in place (emergency stop)."""

    @property
    def mission_running(self) -> bool:
        """False: the operator paused the mission (the leader gets ``HOLD``)."""

    def on_frame(self, now_s: float, frame, jpeg: bytes | None) -> None: ...

    def on_telemetry(self, now_s: float, m: Telemetry, rssi_dbm: int) -> None: ...

    def tick(self, now_s: float) -> None: ...


class GroundStation:
    def __init__(self, cal: Calibration, radio: XBeeRadio, client: DroneClient, *,
                 site: SiteMap | None = None, leader_addr16: int = 0x0010, mavlink=None,
                 video=None, sources: LineSources | None = None) -> None:
        """``site``: the map waypoints are checked against (every source, page or not);
        ``mavlink``, ``video``: the drone's line and camera (``tick`` needs both);
        ``sources``: the command-line waypoints (clicks port, file, standard input)."""
        self.console: OperatorConsole | None = None
        """The operator's interface, when there is one (``--ui``)."""
        self.cal, self.radio, self.client = cal, radio, client
        self.site = site if site is not None else SiteMap()
        self.leader_addr16 = leader_addr16
        self.mavlink, self.video = mavlink, video
        self.sources = sources if sources is not None else LineSources()
        self._problem_shown: str | None = None
        self.detector = LeaderDetector()
        self.queue = WaypointQueue()
        self.leader: tuple[float, float, float] | None = None
        self.leader_start: tuple[float, float, float] | None = None
        self.waypoints_refused = 0
        """Waypoints the site map refused, from every source."""
        self._seq = 0
        self.commands_held = 0
        """Periods whose command was held back: the radio still had MAX_IN_FLIGHT."""
        self._held_since_s: float | None = None
        self._keeper: Keeper | None = None
        self._rejection_log = telemetry_auth.RejectionLog()

    def resume(self, saved: SavedState, path: str) -> None:
        """Go on from a saved state (``--state``, ``saved_state.py``): its waypoint queue and
        ``seq``; saved to ``path`` again whenever they change."""
        self._seq = saved.restore(self.queue)
        self._keeper = Keeper(path, saved)

    @property
    def telemetry_rejected(self) -> dict[str, int] | None:
        """Telemetry refused by the radio's verifier, by reason; None without a key (telemetry
        then goes unauthenticated: ``telemetry_auth.py``)."""
        verifier = self.radio.receiver.verifier
        return None if verifier is None else dict(verifier.rejected)

    @property
    def ready(self) -> bool:
        return self.client.phase == Phase.HOLDING and self.leader_start is not None

    @property
    def input_errors(self) -> int:
        """Command-line waypoint lines that did not parse."""
        return self.sources.input_errors

    def drone_pose(self) -> DronePose | None:
        return DronePose.from_local_ned(self.client.local, self.client.yaw_rad)

    # -- waypoints: the one way in ------------------------------------------------------------
    def place(self, entry: Entry) -> Waypoint:
        """An operator's waypoint from any source (the page, the harness's clicks, a file,
        standard input), anchored to the ground now and checked against the site map
        (``waypoints.anchor``), then queued. Raises ``WaypointRefused`` (``NotAnchoredYet``
        before the drone's position or the leader's start is known)."""
        return self.queue.add(self._anchor(entry))

    def move(self, waypoint_id: int, entry: Entry) -> Waypoint | None:
        """A pending waypoint moved to ``entry``, anchored and checked as ``place`` does; None
        if there is no such pending waypoint. Raises ``WaypointRefused``."""
        if not self.queue.has_pending(waypoint_id):
            return None
        return self.queue.move(waypoint_id, self._anchor(entry))

    def _anchor(self, entry: Entry) -> GroundPoint:
        try:
            return anchor(entry, self.cal, self.site, self.drone_pose(), self.leader_start)
        except WaypointRefused:
            self.waypoints_refused += 1
            raise

    def take_waypoints(self) -> None:
        """The command-line sources' due waypoints; a refusal is one line on standard error,
        naming the source, in the words the page shows."""
        for given in self.sources.take(self.client.local is not None, self.ready):
            self._place_given(given)

    def _place_given(self, given: Given) -> None:
        try:
            wp = self.place(given.entry)
        except WaypointRefused as exc:
            print(f"agc-gs: {given.source}: {exc}", file=sys.stderr, flush=True)
            return
        print(f"agc-gs: waypoint {wp.id} at ({wp.x_m:.2f}, {wp.y_m:.2f}) m from "
              f"{given.source}", file=sys.stderr, flush=True)

    # -- each tick ----------------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        self.client.receive(self.mavlink.read_available())
        frame = self.video.latest()
        if frame is not None:
            self._see(frame)
            if self.console is not None:
                self.console.on_frame(now_s, frame, self.video.last_jpeg)
        self.take_waypoints()
        self.take_telemetry(now_s)
        if self.console is not None:
            self.console.tick(now_s)
        self._command_leader(now_s)
        self.client.step(now_s, self._leader_offset())
        if self.client.problem != self._problem_shown:
            self._problem_shown = self.client.problem
            print(f"agc-gs: drone link: {self.client.problem or 'fine again'}", file=sys.stderr,
                  flush=True)
        out = self.client.take_output()
        if out:
            self.mavlink.write(out)
        if self._keeper is not None:
            self._keeper.maybe_save(now_s, self.queue, self._seq)

    def take_telemetry(self, now_s: float) -> None:
        """The robots' telemetry the radio took (with a key: only authenticated, from a
        known robot, never replayed): the leader's may advance the queue."""
        for rec in self.radio.poll():
            m = rec.message
            if not isinstance(m, Telemetry):
                continue
            if m.robot_id == 0 and m.state & RobotState.WAYPOINT_REACHED and \
                    self.queue.mark_reached(m.waypoint_id):
                print(f"agc-gs: waypoint {m.waypoint_id} reached", file=sys.stderr, flush=True)
            if self.console is not None:
                self.console.on_telemetry(now_s, m, rec.rssi_dbm)
        rejected = self.telemetry_rejected
        line = None if rejected is None else self._rejection_log.due(now_s, rejected)
        if line is not None:
            print(f"agc-gs: {line}", file=sys.stderr, flush=True)

    def _leader_offset(self) -> tuple[float, float] | None:
        """The leader's ground position from the point under the camera (metres east, north),
        for the drone to hold; None when not seen or the operator holds the drone."""
        drone = self.drone_pose()
        if self.leader is None or drone is None or (
                self.console is not None and self.console.holding_drone):
            return None
        return self.leader[0] - drone.east_m, self.leader[1] - drone.north_m

    def _see(self, frame) -> None:
        drone = self.drone_pose()
        if drone is None:
            return
        sighting = self.detector.detect(frame)
        if sighting is None:
            self.leader = None
            return
        self.leader = leader_pose(self.cal, sighting, drone.east_m, drone.north_m,
                                  drone.height_m, drone.yaw_rad)
        if self.leader_start is None and self.client.phase == Phase.HOLDING:
            self.leader_start = self.leader

    def _command_leader(self, now_s: float) -> None:
        """The queue's command for the leader (``WaypointQueue.command``), over the radio."""
        if self.leader is None:
            return
        command = self.queue.command(self.leader[:2], self.leader[2])
        if command is None or self._radio_full(now_s):
            return
        self._seq = (self._seq + 1) & 0xFFFF
        flags = WaypointFlags.LAST if command.last else WaypointFlags.NONE
        if self.console is not None and not self.console.mission_running:
            flags |= WaypointFlags.HOLD
        self.radio.send(self.leader_addr16, WaypointCommand(
            self._seq, int(now_s * 1000) & 0xFFFFFFFF, command.waypoint_id, flags,
            command.d_m, command.alpha_rad))

    def _radio_full(self, now_s: float) -> bool:
        """The radio still holds ``MAX_IN_FLIGHT`` commands to the leader: hold this one."""
        if self.radio.in_flight(self.leader_addr16) < MAX_IN_FLIGHT:
            self._held_since_s = None
            return False
        if self._held_since_s is None:
            self._held_since_s = now_s
        if now_s - self._held_since_s < STATUS_TIMEOUT_S:
            self.commands_held += 1
            return True
        self.radio.forget_in_flight()
        self._held_since_s = None
        return False


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="agc-gs run", description="The whole ground station as one "
                      "fixed-step process: radio, drone over MAVLink, video, waypoints.")
    p.add_argument("--radio", required=True, metavar="PORT", help="XBee in API mode 2")
    p.add_argument("--mavlink", required=True, metavar="URL", type=_mavlink_url,
                   help="the drone: a serial line (device path or pyserial URL), "
                        "udpin:HOST:PORT (listen; e.g. udpin:0.0.0.0:14550), udpout:HOST:PORT, "
                        "tcp:HOST:PORT (connect; SITL: tcp:127.0.0.1:5760) or tcpin:HOST:PORT "
                        "(listen for one peer)")
    p.add_argument("--video", required=True, metavar="SOURCE",
                   help="harness:PORT, or a device index, file or URL for cv2.VideoCapture")
    p.add_argument("--calib", required=True, metavar="FILE",
                   help="the drone camera's OpenCV calibration (YAML)")
    p.add_argument("--altitude", type=number(*ALTITUDE_M, "m"), default=4.0, metavar="M",
                   help=f"take-off and hold altitude, {ALTITUDE_M[0]:g}-{ALTITUDE_M[1]:g} m "
                        f"(default 4)")
    p.add_argument("--waypoints", metavar="FILE",
                   help="waypoints, one per line: 'U V' pixels or 'm X Y' metres ahead/left of "
                        "the leader's start; '-' reads them from standard input as typed")
    p.add_argument("--clicks", metavar="PORT", help="operator clicks, lines 'click U V'")
    p.add_argument("--leader", type=ADDR16, default=0x0010, metavar="ADDR16",
                   help="the leader's 16-bit radio address, 0x0000-0xFFFD (default 0x0010)")
    p.add_argument("--tlog", default="groundstation.tlog", metavar="FILE",
                   help="every MAVLink packet, in pymavlink's tlog format")
    p.add_argument("--ui", default="127.0.0.1:8080", metavar="HOST:PORT", type=_listen,
                   help="serve the operator's web page there (default 127.0.0.1:8080, "
                        "loopback only; port 0 picks a free one; beyond loopback it needs "
                        "--operators)")
    p.add_argument("--no-ui", action="store_true", help="no web page")
    add_page_arguments(p)
    p.add_argument("--site", metavar="FILE",
                   help="the site map ([site] extent_m and obstacles, TOML): waypoints off "
                        "the ground or on an obstacle are refused, from every source (the page, "
                        "--clicks, --waypoints), with or without the page")
    p.add_argument("--follower", action="append", default=[], metavar="ID=ADDR16",
                   type=_follower,
                   help="a follower the page may send formation changes to, e.g. 1=0x0011: "
                        "robot id 1-255, address 0x0000-0xFFFD (repeat for each)")
    p.add_argument("--mavlink-key", metavar="FILE",
                   help="sign the MAVLink link with this key (a key file as agc-gs keygen "
                        "writes; the drone must hold the same key); unsigned without it")
    p.add_argument("--clock", default="wall", help=f"{', '.join(sorted(CLOCKS))}")
    p.add_argument("--state", metavar="FILE",
                   help="keep the waypoint queue here across restarts (read at start, "
                        "written atomically as it changes)")
    signing.add_arguments(p)
    return p


_FOLLOWER_ID = integer(1, 255)


def _follower(text: str) -> tuple[int, int]:
    """``ID=ADDR16`` -> (robot id 1-255, 16-bit address): an argparse type."""
    rid, sep, addr = text.partition("=")
    try:
        if sep:
            return _FOLLOWER_ID(rid), ADDR16(addr)
    except argparse.ArgumentTypeError:
        pass
    raise argparse.ArgumentTypeError(f"expected ID=ADDR16 like 1=0x0011 (robot id 1-255, "
                                     f"address 0x0000-0xFFFD), got {text!r}")


def _mavlink_url(text: str) -> str:
    """A network URL's host and port checked as it is parsed (a serial line is checked when
    it opens): an argparse type."""
    if scheme_of(text) is not None:
        try:
            parse_address(text)
        except PortError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _listen(text: str) -> str:
    try:
        parse_listen(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port from 0 to 65535, "
                                         f"got {text!r}") from None
    return text


def _check_tlog(path: str) -> None:
    """The ``--tlog`` file can be created or replaced (checked before any port opens)."""
    target = Path(path)
    problem = None
    if target.is_dir():
        problem = "it is a directory"
    elif not target.parent.is_dir():
        problem = f"no directory {str(target.parent)!r}"
    elif not os.access(target if target.exists() else target.parent, os.W_OK):
        problem = "not writable"
    if problem:
        raise TlogError(f"--tlog {path}: cannot write a tlog there ({problem})")


@dataclass
class Opened:
    cal: Calibration
    site: SiteMap
    """Checked for every waypoint, with or without the page."""
    sources: LineSources
    clock: Clock
    ports: dict[str, Port]
    mavlink: MavlinkLine
    video: VideoSource
    radio: XBeeRadio
    mavlink_secret: bytes | None
    epoch_at_zero_s: float
    """Unix time at the clock's zero: the wall's, or the lockstep harness's fixed date."""
    ui: tuple[Desk, str, list[str]] | None
    """The page's desk, URL and warnings about how it listens, when there is a page."""
    followers: dict[int, int]
    saved: SavedState | None = None
    """What ``--state`` held (a fresh state for a new file); None without ``--state``."""


def _open(args) -> Opened:
    """Everything the station needs, or an error the user can act on (one line)."""
    _check_tlog(args.tlog)
    saved = load_state(args.state) if args.state else None
    keys = signing.team_keys(args, args.clock)
    key = keys[0] if keys else None
    counters = signing.counters(key, args)
    followers = dict(args.follower)
    listen = None if args.no_ui else parse_listen(args.ui)
    page = None if listen is None else page_security(args, listen[0])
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
    if isinstance(mavlink, Port):  # a serial line: the lockstep clock counts its bytes
        ports["mavlink"] = mavlink
    if args.clicks:
        ports["clicks"] = open_port("clicks", args.clicks, 115200)

    def serial_video(path: str) -> Port:
        ports["video"] = open_port("video", path, 115200)
        return ports["video"]

    video = open_video(args.video, serial_video, threaded=args.clock == "wall")
    clock.bind_ports(ports)
    radio = XBeeRadio(ports["radio"])
    # the leader's velocity broadcast is for the followers (docs/control.md)
    radio.receiver.ignore = (messages.TYPE_LEADER_VELOCITY,)
    radio.configure({"RN": 3})
    radio.sealer = signing.sealer(key, counters, radio)
    radio.receiver.verifier = telemetry_auth.make_verifier(
        keys, telemetry_auth.robot_addresses(args.leader, followers))
    ui = None
    if listen is not None and page is not None:
        desk = Desk()
        web_ui = WebUi(desk, cal.width_px, cal.height_px, page.guard)
        ui = (desk, web_ui.start(*listen, page.ssl_context), page.warnings)
    sources = LineSources(ports.get("clicks"), planned,
                          stdin_lines() if args.waypoints == "-" else None)
    return Opened(cal, site, sources, clock, ports, mavlink, video, radio, mavlink_secret, epoch,
                  ui, followers, saved)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cv2.setNumThreads(1)  # frames of a few hundred pixels: a thread pool only adds waiting
    try:
        o = _open(args)
    except AgcError as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 2
    try:
        tlog = open(args.tlog, "wb")  # noqa: SIM115 - open for the process's life
    except OSError as exc:
        print(f"agc-gs: error: --tlog {args.tlog}: {exc.strerror}", file=sys.stderr)
        return 2
    client = DroneClient(altitude_m=args.altitude, tlog=tlog.write,
                         signing_key=o.mavlink_secret, epoch_at_zero_s=o.epoch_at_zero_s)
    station = GroundStation(o.cal, o.radio, client, site=o.site, leader_addr16=args.leader,
                            mavlink=o.mavlink, video=o.video, sources=o.sources)
    if o.saved is not None:
        station.resume(o.saved, args.state)
    if o.ui is not None:
        desk, url, warnings = o.ui
        station.console = Console(station, desk, o.followers, leader_addr16=args.leader)
        print(f"agc-gs: operator's page at {url}", file=sys.stderr, flush=True)
        for warning in warnings:
            print(f"agc-gs: warning: {warning}", file=sys.stderr, flush=True)
    stop = {"flag": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    print(f"agc-gs: running; radio {args.radio}, MAVLink {describe(o.mavlink)}, video "
          f"{args.video}", file=sys.stderr, flush=True)
    scheduler = Scheduler(o.clock, [Task("station", RATE_HZ, BUDGET_S, station.tick)], RATE_HZ)
    try:
        scheduler.run(lambda: stop["flag"])
    except AgcError as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 1
    finally:
        tlog.close()
        o.video.close()
    report = scheduler.report()
    rejected = station.telemetry_rejected
    print("agc-gs: telemetry not authenticated (no key)" if rejected is None else
          f"agc-gs: telemetry rejected in all: {telemetry_auth.describe(rejected)}",
          file=sys.stderr)
    print(f"agc-gs: stopped; frames {o.video.frames} (received {o.video.received}), drone "
          f"{client.phase.value}, waypoints reached {len(station.queue.reached)}, refused "
          f"{station.waypoints_refused}, commands held back {station.commands_held}; ticks "
          f"{report['ticks']}, overruns {report['overruns']}, missed {report['missed']}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
