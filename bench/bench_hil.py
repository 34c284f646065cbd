"""Benchmark of the HIL harness: the real-time factor of the paper mission in lockstep.

    python bench/bench_hil.py [--duration S]

Runs the paper scenario (leader, two followers, each its firmware process) for the given
simulated time and reports simulated seconds per wall second, with the ground station and the
drone in the loop (the default) and without (the operator sends (d, alpha) itself); then the
default in ``--realtime`` mode (firmware and ground station on wall clocks) for
``--realtime-s``: each process's ticks, deadline overruns and missed periods, and the video
frames per second that reached the ground station. Then a second, shorter run
under cProfile says where the world process spends its time (``select`` = waiting for the
firmware processes); the profiler slows that run, so its factor is not reported. Wall-clock
numbers: they depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
from pathlib import Path

from agc.hil.run import run
from agc.hil.scenario import load, with_ground_station


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--realtime-s", type=float, default=20.0, help="real-time run length")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        summary = run(load("paper"), Path(tmp) / "run", duration_s=args.duration)
        direct = run(with_ground_station(load("paper"), False), Path(tmp) / "direct",
                     duration_s=args.duration)
        rt = run(load("paper"), Path(tmp) / "realtime", duration_s=args.realtime_s,
                 realtime=True)
        prof = cProfile.Profile()
        prof.enable()
        run(load("paper"), Path(tmp) / "profiled", duration_s=min(20.0, args.duration))
        prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())  # tottime of every function
    waiting = sum(v[2] for k, v in stats.stats.items() if "select" in k[2] or "poll" in k[2])
    for label, sm in (("with the ground station", summary), ("operator sends (d, alpha)", direct)):
        print(f"paper scenario, {label}: {sm['sim_time_s']:.1f} s simulated in "
              f"{sm['wall_time_s']:.1f} s wall: x{sm['realtime_factor']:.2f} real time")
    print(f"world process (profiled run): {waiting / total:.0%} of its time waiting on the "
          f"firmware processes, {1 - waiting / total:.0%} computing")
    feed_fps = rt["drone"]["feed_frames"] / rt["sim_time_s"]
    print(f"real-time mode, {rt['sim_time_s']:.1f} s: video to the ground station "
          f"{feed_fps:.1f} fps of {rt['drone']['frames'] / rt['sim_time_s']:.1f} rendered")
    for name, d in rt["deadlines"].items():
        print(f"  {name:10s} ticks {d['ticks']}  overruns {d['overruns']}  missed {d['missed']}")
    print(json.dumps({"realtime_factor": summary["realtime_factor"],
                      "realtime_factor_without_ground_station": direct["realtime_factor"],
                      "realtime_feed_fps": feed_fps,
                      "world_waiting_fraction": waiting / total,
                      "lockstep_deadlines": summary["deadlines"],
                      "realtime_deadlines": rt["deadlines"]}))


if __name__ == "__main__":
    main()
