"""``agc-hil export RUN_DIR --mcap``: ``run.mcap`` from what a run directory holds, for an
older run or one made with ``--no-mcap``, in either profile, with the live recording's
topics and fields.

From: ``scenario.toml`` (the site), ``trajectories.csv`` (poses, the frame tree, the
distances), ``telemetry.csv`` (telemetry and formation; it has no sequence numbers or sender
clocks), ``events.json``, ``air.pcap`` (every radio frame), ``groundstation.tlog`` (MAVLink)
and every ``NAME.log``. Not there, so not exported: images and camera blocks, the drone's
pose, the cameras' pan (their frames are drawn looking straight ahead). Written to
``run.mcap.tmp`` and renamed, so a failed export leaves no half file.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from agc.hil.mcap import McapError, model, topics
from agc.hil.mcap.model import LogTail, Pose, TlogReader, ns
from agc.hil.mcap.record import OBSTACLE_HEIGHT_M, Fanout
from agc.hil.radio.pcap import read_records
from agc.hil.scenario import parse
from agc.hil.summary import TELEMETRY_KEYS

FLOAT_SUFFIXES = ("_m", "_rad", "_mps", "_radps", "_per_s")
"""Telemetry keys with these endings are real numbers; the others are counts or flags."""


def export(run_dir: Path, profile: str = "foxglove", force: bool = False) -> Path:
    """Write ``run_dir/run.mcap``; returns its path. Raises ``McapError`` for a directory
    that is no run's, or one that has a ``run.mcap`` already (unless ``force``)."""
    for need in ("scenario.toml", "trajectories.csv"):
        if not (run_dir / need).exists():
            raise McapError(f"{run_dir} is not a run directory (no {need})")
    out = run_dir / "run.mcap"
    if out.exists() and not force:
        raise McapError(f"{out} exists (--force to replace it)")
    scenario = parse((run_dir / "scenario.toml").read_text(), str(run_dir / "scenario.toml"))
    tmp = run_dir / "run.mcap.tmp"
    tmp.unlink(missing_ok=True)
    sink, close = _open(tmp, profile)
    try:
        sink.scene(0, scenario.obstacles, scenario.waypoints, OBSTACLE_HEIGHT_M)
        _trajectories(sink, scenario, run_dir / "trajectories.csv")
        _telemetry(sink, scenario, run_dir / "telemetry.csv")
        _events(sink, run_dir / "events.json")
        _radio(sink, run_dir / "air.pcap")
        _mavlink(sink, run_dir / "groundstation.tlog")
        _logs(sink, run_dir)
    finally:
        close()
    os.replace(tmp, out)
    return out


def _open(path: Path, profile: str):
    if profile == "ros2":
        from agc.hil.mcap.ros2 import Ros2Sink

        s, close = Ros2Sink.open(path)
        return Fanout([s]), close
    if profile != "foxglove":
        raise McapError(f"--mcap-profile: expected foxglove or ros2, got {profile!r}")
    import foxglove

    from agc.hil.mcap.foxglove_sink import FoxgloveSink

    context = foxglove.Context()
    writer = foxglove.open_mcap(path, context=context)
    s = FoxgloveSink(context)

    def close_sink_and_file() -> None:
        s.close()
        writer.close()

    return Fanout([s]), close_sink_and_file


def _trajectories(sink, scenario, path: Path) -> None:
    leader = scenario.leader.name
    pairs = model.distance_pairs(leader, [f.name for f in scenario.followers])
    offsets = {f.name: f.params().follower.camera_offset_l_m for f in scenario.followers}
    with path.open(newline="") as f:
        rows = csv.reader(f)
        head = next(rows, None)
        if head is None:
            return
        names = [c.removesuffix("_x_m") for c in head[1::3]]
        for row in rows:
            try:
                values = [float(v) for v in row]
            except ValueError:
                break  # a row cut short by a kill: the record ends there
            if len(values) != len(head):
                break
            t_ns, xy, tfs = ns(values[0]), {}, []
            for i, name in enumerate(names):
                x, y, h = values[1 + 3 * i:4 + 3 * i]
                p = Pose(topics.ros_name(name), x, y, 0.0, h)
                xy[name] = (x, y)
                sink.pose(t_ns, p)
                tfs.append(model.robot_transform(p))
                if name in offsets:
                    tfs.append(model.follower_camera(p.name, offsets[name], 0.0))
            sink.transforms(t_ns, tfs)
            sink.distances(t_ns, {key: ((xy[a][0] - xy[b][0]) ** 2 +
                                        (xy[a][1] - xy[b][1]) ** 2) ** 0.5
                                  for a, b, key in pairs if a in xy and b in xy})


def _telemetry(sink, scenario, path: Path) -> None:
    from types import SimpleNamespace

    from agc.link.messages import RobotState

    if not path.exists():
        return
    by_id = {s.robot_id: s.name for s in scenario.robots}
    with path.open(newline="") as f:
        for rec in csv.DictReader(f):
            try:
                values = {k: float(rec[k]) for k in TELEMETRY_KEYS}
                t = float(rec["t_s"])
            except (KeyError, TypeError, ValueError):
                break
            for k in TELEMETRY_KEYS:
                if not k.endswith(FLOAT_SUFFIXES):
                    values[k] = int(values[k])
            values["state"] = RobotState(int(values["state"]))  # an int already (above)
            msg = SimpleNamespace(**values)
            robot = by_id.get(msg.robot_id, f"robot{msg.robot_id}")
            sink.telemetry(ns(t), robot, model.telemetry(msg))
            if robot != scenario.leader.name:
                sink.formation(ns(t), robot, model.formation(msg))


def _events(sink, path: Path) -> None:
    if path.exists():
        for e in json.loads(path.read_text()):
            sink.event(ns(e["t_s"]), model.event_detail(e))


def _radio(sink, path: Path) -> None:
    if path.exists():
        for t, psdu in read_records(path.read_bytes()):
            sink.radio(ns(t), model.radio_frame(psdu))


def _mavlink(sink, path: Path) -> None:
    if path.exists():
        for t, way, msg in TlogReader().feed(path.read_bytes()):
            sink.mavlink(ns(t), way, model.mavlink(msg))


def _logs(sink, run_dir: Path) -> None:
    lines = []
    for path in sorted(run_dir.glob("*.log")):
        lines += [(t, path.stem, level, text)
                  for t, level, text in LogTail(path.stem, path).read(0.0, final=True)]
    last = 0
    for t, name, level, text in sorted(lines, key=lambda x: x[0]):
        last = max(last, ns(t))
        sink.log(last, name, level, text)
