"""Benchmark: a sweep's missions on two local Dask workers against the same missions one after
another, on the same machine, in one run.

    python bench/bench_sweep.py [--missions 8] [--duration S] [--workers 2]
                                 [--no-pin | --both]

The missions are the paper scenario without drone or ground station, its markers projected
(geometric), ``--duration`` simulated seconds each, a grid of radio loss x seeds. Serial:
each mission as a sweep task runs it (``task.run_mission``: its harness a subprocess, its
row), one after another in this process. Parallel: ``run_sweep`` on a ``LocalCluster`` of
``--workers`` workers (one thread each), its start-up included, each worker pinned to a core
of its own (``engine.pin_to_a_core``; ``--no-pin``: not; ``--both``: one run each way).
Prints the wall times, their ratio (issue 14 asks for <= 0.6 with two workers) and the
machine's cores and load: a mission is about one core's work (a serial chain with short
parallel bursts), so on two cores two workers each want one.
Every mission must come back ``ok`` with the same figures both ways (checked).

Measured here (2 cores, nothing else running, one run each, ``--both``): 8 missions of 30 s,
serial 73.8 s; pinned 42.2 s (ratio 0.573, each mission 9.85 s against 9.21 s alone),
unpinned 49.0 s (0.664, 11.58 s each). Of 6 s: serial 30.7 s; pinned 0.658, unpinned 0.711
(the cluster's start-up is a tenth of the serial time there).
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
    parser.add_argument("--duration", type=float, default=30.0,
                        help="simulated seconds each (default 30: a mission of 6 s is half "
                             "the local cluster's start-up of about 3 s)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-pin", action="store_true",
                        help="the workers left to the kernel's placement (agc-hil sweep --no-pin)")
    parser.add_argument("--both", action="store_true",
                        help="the parallel run pinned and not, one after the other")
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
        results = {"missions": len(sweep.missions), "sim_s_each": args.duration,
                   "workers": args.workers, "cores": len(os.sched_getaffinity(0)),
                   "load_avg_1min_before": load_before[0], "serial_wall_s": round(serial_s, 1),
                   "mission_wall_s_serial_mean": _mean_wall(serial)}
        pins = (True, False) if args.both else (not args.no_pin,)
        for pin in pins:
            name = "pinned" if pin else "unpinned"
            out = parallel_dir / name
            start = time.monotonic()
            outcome = run_sweep(sweep, out, workers=args.workers, progress=False, pin=pin)
            parallel_s = time.monotonic() - start
            parallel = sorted(outcome.rows.values(), key=lambda r: (r["point"], r["replicate"]))
            assert all(r["status"] == "ok" for r in serial + parallel), \
                [r["reason"] for r in serial + parallel]
            results[name] = {
                "parallel_wall_s": round(parallel_s, 1), "ratio": round(parallel_s / serial_s, 3),
                "mission_wall_s_parallel_mean": _mean_wall(parallel),
                "same_figures": all(a[k] == b[k] for a, b in zip(serial, parallel, strict=True)
                                    for k in sweep.metrics)}
        results["load_avg_1min_after"] = os.getloadavg()[0]
    print(json.dumps(results, indent=1))


def _mean_wall(rows: list[dict]) -> float:
    return round(sum(r["wall_time_s"] for r in rows) / len(rows), 2)


if __name__ == "__main__":
    main()
