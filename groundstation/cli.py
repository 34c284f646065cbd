"""``agc-gs``: the ground station's commands.

    agc-gs send --radio PORT --d METRES --alpha RADIANS --key FILE [--rate 50] [--count N] ...
    agc-gs keygen FILE [--key-id N]
    agc-gs detect IMAGE --calib FILE --altitude METRES [--yaw RADIANS] [--json]
    agc-gs run --radio PORT --mavlink PORT --video harness:PORT --calib FILE [--clicks PORT] ...

``send`` streams waypoint commands to the leader over an XBee radio (the paper's experiment:
a fixed (d, alpha) at 50 Hz) and prints what it sent and the TX status tally. ``detect``
finds the robots in one drone image and prints the leader's ground position and heading
relative to the camera. Bad arguments, an unreachable port or a missing calibration file give
one clear line and exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from pathlib import Path

from agc.firmware.cliutil import OneLineParser
from agc.firmware.clock import WallClock
from agc.firmware.drivers.xbee_radio import RadioError, XBeeRadio
from agc.firmware.ports import PortError, open_port
from agc.groundstation import signing
from agc.link import xbee
from agc.link.messages import WaypointCommand, WaypointFlags


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="agc-gs", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    s = sub.add_parser("send", help="stream a fixed (d, alpha) to the leader")
    s.add_argument("--radio", required=True, metavar="PORT", help="XBee in API mode 2")
    s.add_argument("--d", type=float, required=True, metavar="METRES")
    s.add_argument("--alpha", type=float, required=True, metavar="RADIANS")
    s.add_argument("--rate", type=float, default=50.0, metavar="HZ")
    s.add_argument("--count", type=int, default=0, help="stop after N messages (0: Ctrl-C)")
    s.add_argument("--dest", type=lambda t: int(t, 0), default=0x0010, metavar="ADDR16")
    s.add_argument("--baud", type=int, default=115200)
    signing.add_arguments(s)
    k = sub.add_parser("keygen", help="make a team key file (for the robots and this station)")
    k.add_argument("file")
    k.add_argument("--key-id", type=int, default=1, help="0-255; a new id for each rotation")
    sub.add_parser("run", help="the whole ground station: radio, drone, video, waypoints "
                              "(agc-gs run --help)", add_help=False)
    d = sub.add_parser("detect", help="find the robots in one drone image")
    d.add_argument("image")
    d.add_argument("--calib", required=True, metavar="FILE", help="OpenCV calibration YAML")
    d.add_argument("--altitude", type=float, required=True, metavar="METRES")
    d.add_argument("--yaw", type=float, default=0.0, metavar="RADIANS",
                   help="drone heading from north, clockwise")
    d.add_argument("--json", action="store_true")
    return p


def _send(args) -> int:
    if args.d < 0 or abs(args.alpha) > math.pi or args.rate <= 0:
        print("agc-gs: error: need d >= 0, |alpha| <= pi and rate > 0", file=sys.stderr)
        return 2
    key = signing.team_key(args)
    radio = XBeeRadio(open_port("radio", args.radio, args.baud))
    radio.configure({"RN": 3})
    radio.sealer = signing.sealer(key, args, radio)
    clock, stop = WallClock(), {"flag": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    period, sent, t0 = 1.0 / args.rate, 0, clock.now_s()
    while not stop["flag"] and (args.count == 0 or sent < args.count):
        now = clock.now_s()
        msg = WaypointCommand((sent + 1) & 0xFFFF, int(now * 1000) & 0xFFFFFFFF, 1,
                              WaypointFlags.NONE, args.d, args.alpha)
        radio.send(args.dest, msg)
        radio.poll()
        sent += 1
        clock.sleep_until(t0 + sent * period)
    end = clock.now_s() + 0.2
    while clock.now_s() < end and sum(radio.tx_status.values()) < sent:
        radio.poll()
        clock.sleep_until(clock.now_s() + 0.01)
    names = {xbee.TX_SUCCESS: "success", xbee.TX_NO_ACK: "no_ack",
             xbee.TX_CCA_FAILURE: "cca_failure"}
    tally = {names.get(k, f"0x{k:02X}"): v for k, v in sorted(radio.tx_status.items())}
    print(json.dumps({"sent": sent, "d_m": args.d, "alpha_rad": args.alpha,
                      "rate_hz": args.rate, "dest": f"0x{args.dest:04X}", "tx_status": tally}))
    return 0


def _keygen(args) -> int:
    if not 0 <= args.key_id <= 255:
        raise ValueError(f"--key-id must be 0-255, got {args.key_id}")
    key = signing.write_new_key(args.file, args.key_id)
    print(f"agc-gs: team key id {key.key_id} written to {args.file} (mode 600), fingerprint "
          f"{key.fingerprint}; copy it to each robot and name it in [security] key_file",
          file=sys.stderr)
    return 0


def _detect(args) -> int:
    import cv2

    from agc.groundstation.detect import LeaderDetector, follower_blobs
    from agc.groundstation.locate import leader_pose
    from agc.groundstation.pinhole import load_calibration

    cal = load_calibration(args.calib)
    frame = cv2.imread(args.image) if Path(args.image).is_file() else None
    if frame is None:
        print(f"agc-gs: error: cannot read image {args.image}", file=sys.stderr)
        return 2
    sighting = LeaderDetector().detect(frame)
    out: dict = {"image": args.image, "leader": None,
                 "followers": [None if b is None else {"u": b.u, "v": b.v}
                               for b in follower_blobs(frame, 3)]}
    if sighting is not None:
        x, y, h = leader_pose(cal, sighting, 0.0, 0.0, args.altitude, args.yaw)
        out["leader"] = {"body_px": sighting.body_px, "head_px": sighting.head_px,
                         "confidence": sighting.confidence, "east_m": x, "north_m": y,
                         "heading_rad": h}
    if args.json:
        print(json.dumps(out))
    elif sighting is None:
        print("leader: not seen")
    else:
        lead = out["leader"]
        print(f"leader: {lead['east_m']:+.3f} m east, {lead['north_m']:+.3f} m north of the "
              f"camera, heading {math.degrees(lead['heading_rad']):+.1f} deg from east "
              f"(pixels {sighting.body_px[0]:.1f}, {sighting.body_px[1]:.1f}; confidence "
              f"{sighting.confidence:.2f})")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["run"]:
        from agc.groundstation.station import main as run_main

        return run_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        if args.command == "keygen":
            return _keygen(args)
        return _send(args) if args.command == "send" else _detect(args)
    except (PortError, RadioError, ValueError) as exc:
        print(f"agc-gs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
