"""Benchmark of the followers' ArUco tags in the drone's 720p video: how often each id is
found, whether any is ever named wrongly, and the cost per frame.

    python bench/bench_tags.py [FRAMES]      # default 10000 (about 10 minutes on 2 cores)

A V of eight followers drives a figure of eight under the drone at 8 m
(``hil/drone/flyover.py``), rendered by the harness's drone camera at 1280x720 with sensor
noise (4 DN): tags about 25 px wide. Two detectors see every frame:
- the station's (``TagTracker`` with the team's ids 1-8, windows while tracking), and
- a whole-frame search every frame for every id of the dictionary (0-49), which is what the
  station does when it has lost the team, and counts ids that are not on any robot.
A wrong id is a sighting farther than 20 px (under a robot's width) from the robot with that
id, or an id no robot carries. Wall-clock numbers: machine-dependent.

Measured (10^4 frames, tags 23.5-26.5 px wide; a shared 2-core machine with others' jobs
running, load about 4; OpenCV 5.1 on one thread):
    windowed (the station):  every id in 100.00 % of frames (80,000 of 80,000), 0 wrong ids,
                             4.5 ms a frame (one whole-frame search, the first frame)
    whole frame, ids 0-49:   every id in 99.87 % of frames or more (the fast threshold alone:
                             the station's windows retry with OpenCV's three), 0 wrong ids,
                             8.2 ms a frame
"""

from __future__ import annotations

import json
import math
import sys
import time

import cv2
import numpy as np

from agc.groundstation.pinhole import ground_to_pixels
from agc.groundstation.tags import TAG_IDS, TagTracker
from agc.hil.drone.camera import ROBOT_TOP_M, DroneCameraRenderer
from agc.hil.drone.flyover import calibration_720p, flyover

TEAM = range(1, 9)
WRONG_PX = 20.0


class Tally:
    def __init__(self) -> None:
        self.seen = dict.fromkeys(TEAM, 0)
        self.wrong = 0
        self.seconds = 0.0

    def add(self, found: dict, truth: dict, seconds: float) -> None:
        self.seconds += seconds
        for rid, s in found.items():
            if rid not in truth or math.dist((s.u, s.v), truth[rid]) > WRONG_PX:
                self.wrong += 1
            else:
                self.seen[rid] += 1

    def report(self, frames: int) -> dict:
        return {"found_min_pct": round(100 * min(self.seen.values()) / frames, 3),
                "found_by_id": self.seen, "wrong_ids": self.wrong,
                "ms_per_frame": round(self.seconds / frames * 1e3, 2)}


def run(frames: int) -> dict:
    cal = calibration_720p()
    renderer = DroneCameraRenderer(cal, (), seed=11, noise_dn=4.0)
    station, whole = TagTracker(TEAM), TagTracker(TAG_IDS)
    tallies = {"windowed": Tally(), "whole_frame": Tally()}
    widths = []
    for shot in flyover(frames=frames, seed=11):
        followers = shot.robots[1:]
        px = ground_to_pixels(cal, np.array([[r.x_m - shot.cam_east_m, r.y_m - shot.cam_north_m]
                                             for r in followers]),
                              shot.altitude_m - ROBOT_TOP_M, shot.yaw_rad)
        truth = {r.tag_id: p for r, p in zip(followers, px, strict=True)}
        frame = renderer.render(shot.cam_east_m, shot.cam_north_m, shot.altitude_m,
                                shot.yaw_rad, shot.robots)
        t0 = time.perf_counter()
        found = station.detect(frame)
        t1 = time.perf_counter()
        whole.last.clear()  # forget: the whole frame every time
        whole.missed.clear()
        everything = whole.detect(frame)
        t2 = time.perf_counter()
        tallies["windowed"].add(found, truth, t1 - t0)
        tallies["whole_frame"].add(everything, truth, t2 - t1)
        widths += [s.width_px for s in found.values()]
    out = {name: t.report(frames) for name, t in tallies.items()}
    out["frames"] = frames
    out["tag_width_px"] = [round(min(widths), 1), round(max(widths), 1)]
    out["station_full_searches"] = station.full_searches
    return out


def main() -> None:
    cv2.setNumThreads(1)  # as the station runs
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    result = run(frames)
    for name in ("windowed", "whole_frame"):
        r = result[name]
        print(f"{name}: every id found in {r['found_min_pct']:.2f} % of frames or more, "
              f"{r['wrong_ids']} wrong ids, {r['ms_per_frame']:.1f} ms a frame")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
