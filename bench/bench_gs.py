"""Benchmark of the ground station's per-frame work against the camera's frame period.

    python bench/bench_gs.py

For frames rendered by the harness's drone camera at 640x480 and 1280x720: leader detection
(with its search window, as in a run, and the whole-frame search of the first frame), the
pinhole model to the leader's ground pose and the waypoint's (d, alpha), and the waypoint
message's encoding. Reported per frame in milliseconds and as a share of the 33.3 ms period
of a 30 fps camera. Wall-clock numbers: machine-dependent.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from agc.groundstation.detect import LeaderDetector
from agc.groundstation.locate import leader_pose
from agc.groundstation.pinhole import Calibration, bearing_in_robot_frame, load_calibration
from agc.hil.drone.camera import DroneCameraRenderer, RobotTop
from agc.link import messages, xbee

CAL = Path(__file__).parent.parent / "hil" / "data" / "drone_camera.yaml"
FRAME_PERIOD_MS = 1000 / 30


def scaled(cal: Calibration, width: int, height: int) -> Calibration:
    k = cal.camera_matrix.copy()
    k[0] *= width / cal.width_px
    k[1] *= height / cal.height_px
    return Calibration(k, cal.distortion, width, height)


def per_frame_ms(cal: Calibration, frames: int = 60) -> dict[str, float]:
    renderer = DroneCameraRenderer(cal, (), seed=1)
    shots = [renderer.render(0.0, 0.0, 4.0, 0.2, [RobotTop(0.02 * i, 0.01 * i, 0.3, True)])
             for i in range(frames)]
    detector = LeaderDetector()
    t_detect = t_rest = 0.0
    first = None
    for i, frame in enumerate(shots):
        t0 = time.perf_counter()
        sighting = detector.detect(frame)
        t1 = time.perf_counter()
        x, y, h = leader_pose(cal, sighting, 0.0, 0.0, 4.0, 0.2)
        d, a = bearing_in_robot_frame((x, y), h, (2.0, 1.0))
        msg = messages.WaypointCommand(i + 1, i, 1, messages.WaypointFlags.NONE, d, a)
        xbee.encode(xbee.TxRequest16(0, 0x0010, 0, messages.encode(msg)))
        t2 = time.perf_counter()
        if i == 0:
            first = (t1 - t0) * 1e3
        else:
            t_detect += t1 - t0
            t_rest += t2 - t1
    n = frames - 1
    return {"first_frame_full_search_ms": first, "detect_ms": t_detect / n * 1e3,
            "pinhole_and_message_ms": t_rest / n * 1e3,
            "total_ms": (t_detect + t_rest) / n * 1e3}


def main() -> None:
    cal = load_calibration(CAL)
    results = {}
    for w, h in ((640, 480), (1280, 720)):
        r = per_frame_ms(scaled(cal, w, h))
        results[f"{w}x{h}"] = r
        print(f"{w}x{h}: detect {r['detect_ms']:.3f} ms (first frame, whole-frame search: "
              f"{r['first_frame_full_search_ms']:.2f} ms), pinhole + message "
              f"{r['pinhole_and_message_ms']:.3f} ms; total {r['total_ms']:.3f} ms = "
              f"{r['total_ms'] / FRAME_PERIOD_MS:.1%} of a 30 fps frame period")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
