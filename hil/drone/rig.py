"""The drone in the world: the emulated ArduCopter on the world's clock, its MAVLink on a pty
(a telemetry radio's serial line) and its camera's frames on another pty.

The autopilot ticks every 10 ms of world time; MAVLink bytes from the ground station wait for
the next advance like radio bytes (so lockstep stays exact). The camera renders at ``fps``;
each frame goes out as ``AGCF``, a 4-byte little-endian length and a JPEG, and is kept as
``latest_jpeg`` for the real-time MJPEG stream. In real-time mode a frame already a period late
is dropped, so rendering never holds up the answers the firmware is waiting for.
"""

from __future__ import annotations

import random
import struct
import zlib
from importlib import resources

import cv2
import numpy as np

from agc.groundstation import mavlink_signing
from agc.groundstation.pinhole import ground_to_pixels, load_calibration
from agc.hil.drone.autopilot import Autopilot
from agc.hil.drone.camera import ROBOT_TOP_M, DroneCameraRenderer, RobotTop
from agc.hil.drone.copter import Quadcopter
from agc.hil.pty import PtyPort
from agc.hil.scenario import Scenario
from agc.hil.world import DevicePort, World

OWNER = "drone"
AUTOPILOT_PERIOD_S = 0.01
JPEG_QUALITY = 85
FRAME_MAGIC = b"AGCF"
"""Each video frame on the feed: this, a 4-byte little-endian length, the JPEG. A reader that
joins mid-stream (opening a serial port flushes what was waiting) resyncs on it."""


def default_calibration() -> str:
    return str(resources.files("agc.hil").joinpath("data/drone_camera.yaml"))


class DroneRig:
    def __init__(self, world: World, scenario: Scenario, owner: str = OWNER,
                 signing_key: bytes | None = None,
                 epoch_at_zero_s: float = mavlink_signing.SIM_EPOCH_S) -> None:
        """``owner``: whose serial lines the MAVLink and video ports are (the ground
        station's, when it is in the loop)."""
        self.world, self.owner = world, owner
        cal = load_calibration(scenario.drone_calibration or default_calibration())
        self.autopilot = Autopilot(signing_key=signing_key, epoch_at_zero_s=epoch_at_zero_s,
                                   copter=Quadcopter(north_m=scenario.drone_y_m,
                                                     east_m=scenario.drone_x_m))
        self.renderer = DroneCameraRenderer(cal, scenario.obstacles,
                                            zlib.crc32(f"drone:{world.seed}".encode()),
                                            scenario.site_extent_m)
        self.mavlink_loss = scenario.mavlink_loss
        self.mavlink_lost = 0
        """Bursts of MAVLink lost (either way), with ``mavlink_loss``."""
        self._loss_rng = random.Random(f"mavlink:{world.seed}")
        self.mavlink = DevicePort(owner, "mavlink", PtyPort(), None, consumer=self._receive)
        # a participant reads every frame (lockstep accounts for every byte): never drop
        self.video = DevicePort(owner, "video", PtyPort(max_pending_bytes=1 << 31), None)
        world.add_ports([self.mavlink, self.video])
        self.latest_jpeg: bytes | None = None
        self.frames = 0
        self.dropped_frames = 0
        self.feed_frames = 0
        """Frames written whole to the ground station's video feed."""
        self.flying_frames = 0
        self.centred_frames = 0
        """Frames (while flying above 2 m) with the leader in the central 20 % of the image:
        within 10 % of the width and of the height of the centre."""
        self._period_s = 1.0 / scenario.drone_fps
        self._leader = scenario.leader.name
        self._followers = [f.name for f in scenario.followers]
        world.every(AUTOPILOT_PERIOD_S, self._tick)
        world.every(1.0 / scenario.drone_fps, self._frame, reads_bodies=True)

    def _count_centred(self, leader: RobotTop, c) -> None:
        cal = self.renderer.cal
        (u, v), = ground_to_pixels(cal, np.array([[leader.x_m - c.east_m,
                                                   leader.y_m - c.north_m]]),
                                   c.altitude_m - ROBOT_TOP_M, c.yaw_rad)
        self.flying_frames += 1
        if abs(u - cal.width_px / 2) <= 0.1 * cal.width_px and \
                abs(v - cal.height_px / 2) <= 0.1 * cal.height_px:
            self.centred_frames += 1

    @property
    def ports(self) -> dict[str, DevicePort]:
        return {"mavlink": self.mavlink, "video": self.video}

    def _lost(self) -> bool:
        lost = self.mavlink_loss > 0 and self._loss_rng.random() < self.mavlink_loss
        self.mavlink_lost += lost
        return lost

    def _receive(self, data: bytes) -> None:
        if not self._lost():
            self.autopilot.receive(data)

    def _tick(self, now_s: float) -> None:
        self.autopilot.tick(now_s)
        out = self.autopilot.take_output()
        if out and not self._lost():
            self.mavlink.write(out)

    def _frame(self, now_s: float) -> None:
        if self.world.wall_now_s is not None and self.world.wall_now_s() - now_s > self._period_s:
            self.dropped_frames += 1  # real time and already late: a real camera drops it too
            return
        c = self.autopilot.copter
        robots = [RobotTop(r.x_m, r.y_m, r.heading_rad, True) for r in
                  [self.world.rigs[self._leader].robot]]
        robots += [RobotTop(self.world.rigs[n].robot.x_m, self.world.rigs[n].robot.y_m,
                            self.world.rigs[n].robot.heading_rad, False, i)
                   for i, n in enumerate(self._followers)]
        image = self.renderer.render(c.east_m, c.north_m, max(c.altitude_m, 0.5), c.yaw_rad,
                                     robots)
        if c.altitude_m > 2.0:
            self._count_centred(robots[0], c)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self.latest_jpeg = jpeg.tobytes()
            self.frames += 1
            if self.owner == OWNER:
                return
            if self.world.wall_now_s is not None and self.video.pty.has_pending:
                self.dropped_frames += 1  # real time, the reader is behind: drop whole frames
            else:  # a ground station takes the feed
                self.video.write(FRAME_MAGIC + struct.pack("<I", len(self.latest_jpeg))
                                 + self.latest_jpeg)
                self.feed_frames += 1
