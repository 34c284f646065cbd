"""What the MCAP recording costs a mission: the same short paper mission with no recording,
with ``run.mcap`` in the ``foxglove`` profile and in the ``ros2`` profile, without and with
the ground station and the drone.

    python bench/bench_mcap.py [--duration S] [--repeat N] [--skip-gs] [--profiles ...]

Runs are interleaved (none, foxglove, ros2, none, ...) so a change in the machine's load
hits each alike; each figure is the median over ``--repeat`` runs. Per run: the wall time of
the whole ``run()`` (building the stage, the mission, stopping the team, closing the files),
the world process's CPU time while serving (the summary's ``cpu_s.world``) and the harness
process's CPU over the whole ``run()`` (``process_cpu_s``: the image worker and the writer's
threads included, and the closing of the file). Wall time on a shared machine is noisy: read
the CPU figures beside it. The goal: at most 10 % of the mission's wall time.

Measured (10 s of the paper mission, medians of 2, this 2-core machine shared with others'
benchmarks; same trajectories with and without in every run):

| mission | recording | wall s | world CPU s | harness CPU s | added CPU / wall |
| --- | --- | --- | --- | --- | --- |
| without the drone | none | 5.23 | 1.14 | 1.24 | |
| | foxglove | 5.74 (+9.6 %) | 1.37 (+20 %) | 1.46 (+18 %) | 4.3 % |
| | ros2 | 5.37 (+2.6 %) | 1.29 (+13 %) | 1.37 (+11 %) | 2.5 % |
| drone + ground station | none | 9.10 | 2.45 | 2.77 | |
| | foxglove | 10.13 (+11 %) | 2.89 (+18 %) | 3.16 (+14 %) | 4.2 % |
| | ros2 | 10.31 (+13 %) | 2.89 (+18 %) | 3.20 (+15 %) | 4.6 % |

An earlier run of the same (3 repeats, without the drone) gave foxglove -1.7 % wall and
ros2 +10.7 %: the wall figures move by about 10 % from run to run here; the recording's own
CPU, 4-5 % of the mission's wall, is the steadier figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from agc.hil.mcap.record import McapOptions
from agc.hil.run import run
from agc.hil.scenario import load, with_ground_station

CONFIGS = {"none": None, "foxglove": McapOptions(), "ros2": McapOptions(profile="ros2")}


def one(ground_station: bool, mcap: McapOptions | None, out: Path, duration_s: float) -> dict:
    cpu0, wall0 = time.process_time(), time.monotonic()
    s = run(with_ground_station(load("paper"), ground_station), out, duration_s=duration_s,
            mcap=mcap)
    wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
    mcap_path = out / "run.mcap"
    return {"wall_s": wall, "world_cpu_s": s["cpu_s"]["world"], "process_cpu_s": cpu,
            "sim_time_s": s["sim_time_s"], "trajectory_sha256": s["trajectory_sha256"],
            "mcap_bytes": mcap_path.stat().st_size if mcap_path.exists() else 0}


def compare(ground_station: bool, profiles: list[str], duration_s: float, repeat: int,
            tmp: Path) -> dict:
    runs: dict[str, list[dict]] = {p: [] for p in profiles}
    for i in range(repeat):
        for p in profiles:
            runs[p].append(one(ground_station, CONFIGS[p], tmp / f"{p}-{int(ground_station)}-{i}",
                               duration_s))
    med = {p: {k: statistics.median(r[k] for r in rs) for k in
               ("wall_s", "world_cpu_s", "process_cpu_s", "mcap_bytes")}
           for p, rs in runs.items()}
    base = med["none"]
    for p, m in med.items():
        if p != "none":
            m["overhead_pct"] = {k: 100 * (m[k] - base[k]) / base[k]
                                 for k in ("wall_s", "world_cpu_s", "process_cpu_s")}
            m["recording_cpu_pct_of_wall"] = 100 * (m["process_cpu_s"] - base["process_cpu_s"]) \
                / base["wall_s"]
    same = {p: len({r["trajectory_sha256"] for r in runs[p] + runs["none"]}) == 1
            for p in profiles}
    return {"medians": med, "same_trajectories_as_without": same,
            "sim_time_s": runs["none"][0]["sim_time_s"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=10.0, metavar="S")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--skip-gs", action="store_true", help="only the mission without the drone")
    p.add_argument("--profiles", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = p.parse_args()
    profiles = ["none"] + [x for x in args.profiles if x != "none"]
    out = {}
    with tempfile.TemporaryDirectory(prefix="bench-mcap-") as tmp:
        for gs in (False,) if args.skip_gs else (False, True):
            key = "with_ground_station" if gs else "without_ground_station"
            out[key] = compare(gs, profiles, args.duration, args.repeat, Path(tmp))
            print(json.dumps({key: out[key]}, indent=1), flush=True)


if __name__ == "__main__":
    main()
