"""Benchmark of the HIL harness: the real-time factor of the paper mission in lockstep.

    python bench/bench_hil.py [--duration S]

Runs the paper scenario (leader, two followers, each its firmware process) for the given
simulated time and reports simulated seconds per wall second; then the same scenario in
``--realtime`` mode (firmware on wall clocks) for ``--realtime-s`` and each process's ticks,
deadline overruns and missed periods. Then a second, shorter run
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

from hil.run import run
from hil.scenario import load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--realtime-s", type=float, default=20.0, help="real-time run length")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        summary = run(load("paper"), Path(tmp) / "run", duration_s=args.duration)
        rt = run(load("paper"), Path(tmp) / "realtime", duration_s=args.realtime_s,
                 realtime=True)
        prof = cProfile.Profile()
        prof.enable()
        run(load("paper"), Path(tmp) / "profiled", duration_s=min(20.0, args.duration))
        prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())  # tottime of every function
    waiting = sum(v[2] for k, v in stats.stats.items() if "select" in k[2] or "poll" in k[2])
    print(f"paper scenario, {summary['sim_time_s']:.1f} s simulated in "
          f"{summary['wall_time_s']:.1f} s wall: x{summary['realtime_factor']:.2f} real time")
    print(f"world process (profiled run): {waiting / total:.0%} of its time waiting on the "
          f"firmware processes, {1 - waiting / total:.0%} computing")
    print(f"real-time mode, {rt['sim_time_s']:.1f} s:")
    for name, d in rt["deadlines"].items():
        print(f"  {name:10s} ticks {d['ticks']}  overruns {d['overruns']}  missed {d['missed']}")
    print(json.dumps({"realtime_factor": summary["realtime_factor"],
                      "world_waiting_fraction": waiting / total,
                      "lockstep_deadlines": summary["deadlines"],
                      "realtime_deadlines": rt["deadlines"]}))


if __name__ == "__main__":
    main()
