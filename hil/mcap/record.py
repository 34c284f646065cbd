"""The live recording: ``run.mcap`` written as the run goes, and the same channels served over
Foxglove's WebSocket (``--foxglove``), stamped with simulated time.

What it watches, all on the world's thread and none of it changing the run (the same bytes
with and without it, ``tests/test_mcap_record.py``):
- every body's pose, the frame tree and the distances of Figures 7-9, at the recorder's
  instants (``recorder.RATE_HZ``: the physics is already brought up to them, so no new
  integration step is cut);
- every frame on the air, as the pcap gets it (a tee on the air's capture: ACKs included);
- each follower camera's answered frames (``EmulatedPixy.observers``): its blocks, every
  frame; its image at ``camera_rate_hz``, drawn whole from the same discs by a copy of its
  renderer with its own noise (so the camera's own random draws are untouched);
- the drone's video at ``video_rate_hz``: the frames handed to the ground station (a tee on
  the drone's video port; raw frames read from the frame ring and compressed, or the
  real-time feed's JPEGs as they are), stamped when handed over (up to a frame period after
  their instant), with its calibration; none without a ground station (none is drawn);
- the telemetry the scripted operator heard on the air (a perfect monitor) and each
  follower's formation state from it; the recorder's events; the processes' log files and
  the station's tlog (MAVLink), read as they grow.

Cost on the world's thread: a few microseconds a message (``bench/bench_mcap.py``). The
images are drawn and compressed on a worker thread (OpenCV lets go of the GIL) and logged
by the world's thread when done; foxglove-sdk writes and compresses the file in Rust.
Batches: the air, the cameras' blocks, telemetry and events every ``BATCH_PERIOD_S``; logs
and the tlog every ``FILE_PERIOD_S``. Not recorded: RoboClaw traffic.
"""

from __future__ import annotations

import copy
import sys
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from agc.hil import recorder as records
from agc.hil.mcap import model, topics
from agc.hil.mcap.model import CameraModel, LogTail, Pose, TlogReader, ns

if TYPE_CHECKING:
    from foxglove.websocket import WebSocketServer

    from agc.hil.camera import PixyRenderer

PROFILES = ("foxglove", "ros2")
BATCH_PERIOD_S = 0.1
FILE_PERIOD_S = 1.0
SCENE_PERIOD_S = 5.0
"""The site again every so often, so a viewer that joins late has it."""
OBSTACLE_HEIGHT_M = 0.5
JPEG_QUALITY = 80
SWITCH_INTERVAL_S = 0.0005


@dataclass(frozen=True)
class McapOptions:
    """``file``: write ``run.mcap`` in ``profile``; ``foxglove``: HOST:PORT to serve the
    channels live (Foxglove's own schemas whatever the file's profile); rates of the
    recorded images (0: none)."""

    file: bool = True
    profile: str = "foxglove"
    camera_rate_hz: float = 5.0
    video_rate_hz: float = 5.0
    foxglove: str | None = None

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"--mcap-profile: expected one of {', '.join(PROFILES)}, "
                             f"got {self.profile!r}")
        for name in ("camera_rate_hz", "video_rate_hz"):
            rate = getattr(self, name)
            if not 0 <= rate <= 1000:
                raise ValueError(f"{name}: expected 0-1000 Hz, got {rate}")

    @property
    def active(self) -> bool:
        return self.file or self.foxglove is not None


class Fanout:
    """Every call goes to each sink."""

    def __init__(self, sinks: list) -> None:
        self.sinks = sinks

    def __getattr__(self, name: str):
        methods = [getattr(s, name) for s in self.sinks]

        def call(*args):
            for m in methods:
                m(*args)

        setattr(self, name, call)
        return call


class _PcapTee:
    """Stands for the air's pcap writer: writes through, and keeps (time, PSDU) for us."""

    def __init__(self, pcap, frames: list) -> None:
        self._pcap, self._frames = pcap, frames

    def write(self, time_s: float, psdu: bytes) -> None:
        self._pcap.write(time_s, psdu)
        self._frames.append((time_s, psdu))

    def __getattr__(self, name: str):
        return getattr(self._pcap, name)


class McapRecording:
    def __init__(self, world, operator, recorder, drone, run_dir: Path,
                 options: McapOptions) -> None:
        self.world, self.operator, self.recorder, self.drone = world, operator, recorder, drone
        self.run_dir, self.options = run_dir, options
        self.server: WebSocketServer | None = None
        self._closers: list = []
        self.sink: Fanout | None = Fanout(self._open_sinks())  # None once closed
        sc = world.scenario
        self.names = {s.name: topics.ros_name(s.name) for s in sc.robots}
        self._pairs = model.distance_pairs(sc.leader.name, [f.name for f in sc.followers])
        self._frames: list[tuple[float, bytes]] = []
        self._blocks: list[tuple[float, str, int, list]] = []
        self._telemetry_done = 0
        self._events_done = 0
        self._logs: dict[str, LogTail] = {}
        self._log_last_ns = 0
        self._tlog = TlogReader()
        self._tlog_offset = 0
        self._pending: deque[tuple[int, str, Future, CameraModel, list | None]] = deque()
        self._pool: ThreadPoolExecutor | None = None
        self._cameras: dict[str, tuple[PixyRenderer, CameraModel]] = {}
        self._next_image_s: dict[str, float] = {}
        self._next_batch_s = self._next_file_s = self._next_scene_s = 0.0
        if world.air.pcap is not None:
            world.air.pcap = _PcapTee(world.air.pcap, self._frames)
        for spec in sc.followers:
            cam = world.rigs[spec.name].camera
            if cam is not None:
                self._watch_camera(spec.name, cam)
        self._video = self._drone_video() if drone is not None else None
        world.every(1.0 / records.RATE_HZ, self.sample, reads_bodies=True)

    def _open_sinks(self) -> list:
        sinks, o = [], self.options
        path = self.run_dir / "run.mcap"
        if (o.file and o.profile == "foxglove") or o.foxglove is not None:
            import foxglove
            from foxglove.mcap import MCAPWriteOptions

            from agc.hil.mcap.foxglove_sink import FoxgloveSink
            from agc.hil.mcap.live import start_server

            context = foxglove.Context()
            sink = FoxgloveSink(context)
            self._closers.append(sink.close)
            if o.file and o.profile == "foxglove":
                writer = foxglove.open_mcap(path, allow_overwrite=True, context=context,
                                            writer_options=MCAPWriteOptions(
                                                compression_threads=0))
                self._closers.append(writer.close)
            if o.foxglove is not None:
                self.server = start_server(context, o.foxglove)
                self._closers.append(self.server.stop)
            sinks.append(sink)
        if o.file and o.profile == "ros2":
            from agc.hil.mcap.ros2 import Ros2Sink

            sink, close = Ros2Sink.open(path)
            sinks.append(sink)
            self._closers.append(close)
        return sinks

    # -- cameras --------------------------------------------------------------------------
    def _watch_camera(self, robot: str, cam) -> None:
        seed = zlib.crc32(f"mcap:{self.world.seed}:{robot}".encode())
        if cam.renderer is not None:
            renderer = copy.copy(cam.renderer)
            renderer.rng = np.random.default_rng(seed)
        else:
            from agc.hil.camera import PixyRenderer

            renderer = PixyRenderer(cam.width_px, cam.height_px, seed)
        name = topics.camera(robot)
        cm = CameraModel(name, cam.width_px, cam.height_px, cam.focal_px, cam.focal_px,
                         cam.width_px / 2, cam.height_px / 2)
        self._cameras[robot] = (renderer, cm)
        self._next_image_s[robot] = 0.0
        period = 1.0 / self.options.camera_rate_hz if self.options.camera_rate_hz else None

        def seen(now_s: float, frame: int, discs, blocks) -> None:
            self._blocks.append((now_s, robot, frame, blocks))
            if period is not None and now_s >= self._next_image_s[robot]:
                self._next_image_s[robot] = now_s + period
                self._submit(ns(now_s), name, cm, blocks, self._draw_pixy, renderer,
                             list(discs))

        cam.observers.append(seen)

    @staticmethod
    def _draw_pixy(renderer, discs) -> bytes:
        """On the worker: the whole frame, as JPEG."""
        return _jpeg(renderer.render(discs))

    def _drone_video(self) -> CameraModel:
        """The frames the ground station is handed (a tee on the drone's video port): raw
        ones from the frame ring in lockstep, JPEGs in real time; so no frame is drawn twice
        and none at all without a ground station (nobody looks: none is rendered)."""
        from agc.groundstation.frame_feed import RingReader

        cal = self.drone.renderer.cal
        k = cal.camera_matrix
        cm = CameraModel(topics.DRONE_CAMERA, cal.width_px, cal.height_px, float(k[0, 0]),
                         float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                         tuple(float(d) for d in np.ravel(cal.distortion)))
        self._ring = RingReader()
        port = self.drone.video
        write = port.write

        def tee(data: bytes) -> None:
            write(data)
            if self.options.video_rate_hz:
                self._video_frame(data, cm)

        port.write = tee
        return cm

    def _video_frame(self, record: bytes, cm: CameraModel) -> None:
        from agc.groundstation.frame_feed import JPEG_TAG, RAW_TAG, parse_raw_record

        now_s = self.world.events.now_s
        if now_s < self._next_image_s.get("drone", 0.0):
            return
        self._next_image_s["drone"] = now_s + 1.0 / self.options.video_rate_hz
        if record[:4] == JPEG_TAG:
            done: Future = Future()
            done.set_result(record[8:])
            self._pending.append((ns(now_s), topics.DRONE_CAMERA, done, cm, None))
        elif record[:4] == RAW_TAG:
            parsed = parse_raw_record(record, 0)
            frame = self._ring.frame(*parsed[1][:4]) if parsed else None
            if frame is not None:
                self._submit(ns(now_s), topics.DRONE_CAMERA, cm, None, _jpeg, frame)

    def _submit(self, t_ns: int, cam: str, cm: CameraModel, blocks, fn, *args) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="mcap-images")
            sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        self._pending.append((t_ns, cam, self._pool.submit(fn, *args), cm, blocks))

    def _log_images(self, wait: bool = False) -> None:
        """Images the worker has finished, in the order asked for (each channel's times
        stay in order)."""
        sink = self.sink
        assert sink is not None  # not closed
        while self._pending and (wait or self._pending[0][2].done()):
            t_ns, cam, fut, cm, blocks = self._pending.popleft()
            jpeg = fut.result()
            if not jpeg:
                continue
            sink.image(t_ns, cam, jpeg, cm)
            if blocks is not None:
                sink.annotations(t_ns, cam.split("/")[0], blocks)

    # -- the world's clock ----------------------------------------------------------------
    def sample(self, now_s: float) -> None:
        t_ns, sink, rigs = ns(now_s), self.sink, self.world.rigs
        assert sink is not None  # not closed
        tfs, xy = [], {}
        for name, ros in self.names.items():
            r = rigs[name].robot
            p = Pose(ros, r.x_m, r.y_m, 0.0, r.heading_rad)
            xy[name] = (r.x_m, r.y_m)
            sink.pose(t_ns, p)
            tfs.append(model.robot_transform(p))
            cam = rigs[name].camera
            if cam is not None:
                tfs.append(model.follower_camera(ros, cam.offset_m, cam.pan_rad))
        if self.drone is not None:
            c = self.drone.autopilot.copter
            p = model.drone_pose(c.east_m, c.north_m, c.altitude_m, c.yaw_rad, c.roll_rad,
                                 c.pitch_rad)
            sink.pose(t_ns, p)
            tfs += [model.robot_transform(p),
                    model.drone_camera(c.east_m, c.north_m, c.altitude_m, c.yaw_rad)]
        sink.transforms(t_ns, tfs)
        sink.distances(t_ns, {key: ((xy[a][0] - xy[b][0]) ** 2 + (xy[a][1] - xy[b][1]) ** 2)
                              ** 0.5 for a, b, key in self._pairs})
        if self._pending:
            self._log_images()
        if now_s >= self._next_scene_s:
            self._next_scene_s = now_s + SCENE_PERIOD_S
            sc = self.world.scenario
            sink.scene(t_ns, sc.obstacles, sc.waypoints, OBSTACLE_HEIGHT_M)
        if now_s >= self._next_batch_s:
            self._next_batch_s = now_s + BATCH_PERIOD_S
            self._batch(now_s)
        if now_s >= self._next_file_s:
            self._next_file_s = now_s + FILE_PERIOD_S
            self._files(now_s)

    def _batch(self, now_s: float, final: bool = False) -> None:
        sink = self.sink
        assert sink is not None  # not closed
        for t, psdu in self._frames:
            sink.radio(ns(t), model.radio_frame(psdu))
        self._frames.clear()
        for t, robot, frame, blocks in self._blocks:
            sink.blocks(ns(t), robot, frame, blocks)
        self._blocks.clear()
        log, by_id = self.operator.telemetry_log, self._robot_by_id()
        for t, msg in log[self._telemetry_done:]:
            robot = by_id.get(msg.robot_id, f"robot{msg.robot_id}")
            sink.telemetry(ns(t), robot, model.telemetry(msg))
            if robot != self.world.scenario.leader.name:
                sink.formation(ns(t), robot, model.formation(msg))
        self._telemetry_done = len(log)
        events = self.recorder.all_events()
        if not final:  # those before now are final; one at now may still come
            events = [e for e in events if e["t_s"] < now_s]
        for e in events[self._events_done:]:
            sink.event(ns(e["t_s"]), model.event_detail(e))
        self._events_done = max(self._events_done, len(events))

    def _robot_by_id(self) -> dict[int, str]:
        return {s.robot_id: s.name for s in self.world.scenario.robots}

    def _files(self, now_s: float, final: bool = False) -> None:
        """New lines of every process's log, and the station's tlog, so far."""
        sink = self.sink
        assert sink is not None  # not closed
        for path in sorted(self.run_dir.glob("*.log")):
            if path.stem not in self._logs:
                self._logs[path.stem] = LogTail(path.stem, path)
        lines = []
        for name, tail in self._logs.items():
            lines += [(t, name, level, text) for t, level, text in tail.read(now_s, final)]
        for t, name, level, text in sorted(lines, key=lambda x: x[0]):
            self._log_last_ns = max(self._log_last_ns, ns(t))
            sink.log(self._log_last_ns, name, level, text)
        tlog = self.run_dir / "groundstation.tlog"
        if tlog.exists():
            with tlog.open("rb") as f:
                f.seek(self._tlog_offset)
                data = f.read()
            self._tlog_offset += len(data)
            for t, way, msg in self._tlog.feed(data):
                sink.mavlink(ns(t), way, model.mavlink(msg))

    def close(self) -> None:
        """The rest of every record (the processes have exited: their logs are whole), then
        the file. Idempotent."""
        if self.sink is None:
            return
        try:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
            self._log_images(wait=True)
            if self._video is not None:
                self._ring.close()
            now_s = self.world.now_s
            self._batch(now_s, final=True)
            self._files(now_s, final=True)
        finally:
            self.sink = None
            for close in self._closers:
                close()


def _jpeg(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return buf.tobytes() if ok else b""
