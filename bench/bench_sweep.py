"""Benchmark: a sweep's missions on two local Dask workers against the same missions one after
another, on the same machine, in one run.

    python bench/bench_sweep.py [--missions 8] [--duration S] [--workers 2]

The missions are the paper scenario without drone or ground station, its markers projected
(geometric), ``--duration`` simulated seconds each, a grid of radio loss x seeds. Serial:
each mission as a sweep task runs it (``task.run_mission``: its harness a subprocess, its
row), one after another in this process. Parallel: ``run_sweep`` on a ``LocalCluster`` of
``--workers`` workers (one thread each), its start-up included. Prints both wall times, their
ratio (issue 14 asks for <= 0.6 with two workers) and the machine's cores and load: a
mission keeps 1.5-2 cores busy in bursts, so on two cores two workers mostly share them.
Every mission must come back ``ok`` with the same figures both ways (checked).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from agc.hil.sweep.engine import run_sweep
from agc.hil.sweep.spec import parse_sweep
from agc.hil.sweep.task import Context, run_mission

SWEEP = """
[sweep]
name = "bench"
scenario = "paper"
seeds = {seeds}
duration_s = {duration}
metrics = ["distances_m.leader-follower1.mean", "followers.follower1.theta_rms_error_rad"]

[set]
"drone.enabled" = false
"ground_station.enabled" = false
"noise.camera_render" = "geometric"

[grid]
"radio.loss" = [0.0, 0.1]
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--missions", type=int, default=8, help="an even number")
    parser.add_argument("--duration", type=float, default=6.0, help="simulated seconds each")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    sweep = parse_sweep(SWEEP.format(seeds=max(1, args.missions // 2), duration=args.duration),
                        "bench", None)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        serial_dir, parallel_dir = Path(tmp) / "serial", Path(tmp) / "parallel"
        (serial_dir / "missions").mkdir(parents=True)
        ctx = Context(str(serial_dir), sweep.name, sweep.metrics, sweep.base_dir)
        start = time.monotonic()
        serial = [run_mission(m, ctx) for m in sweep.missions]
        serial_s = time.monotonic() - start
        start = time.monotonic()
        outcome = run_sweep(sweep, parallel_dir, workers=args.workers, progress=False)
        parallel_s = time.monotonic() - start
    parallel = sorted(outcome.rows.values(), key=lambda r: (r["point"], r["replicate"]))
    assert all(r["status"] == "ok" for r in serial + parallel), [r["reason"] for r in serial]
    same = all(a[k] == b[k] for a, b in zip(serial, parallel, strict=True) for k in sweep.metrics)
    print(json.dumps({
        "missions": len(sweep.missions), "sim_s_each": args.duration, "workers": args.workers,
        "cores": len(os.sched_getaffinity(0)), "load_avg_1min_before": load_before[0],
        "load_avg_1min_after": os.getloadavg()[0], "serial_wall_s": round(serial_s, 1),
        "parallel_wall_s": round(parallel_s, 1), "ratio": round(parallel_s / serial_s, 3),
        "mission_wall_s_serial_mean": round(sum(r["wall_time_s"] for r in serial)
                                            / len(serial), 2),
        "mission_wall_s_parallel_mean": round(sum(r["wall_time_s"] for r in parallel)
                                              / len(parallel), 2),
        "same_figures": same}, indent=1))


if __name__ == "__main__":
    main()
