"""The drone in the world: the emulated ArduCopter on the world's clock, its MAVLink on a pty
(a telemetry radio's serial line) and its camera's frames on another pty.

The autopilot ticks every 10 ms of world time; MAVLink bytes from the ground station wait for
the next advance like radio bytes (so lockstep stays exact). The camera renders at ``fps``;
each frame goes out as a 4-byte little-endian length and a JPEG, and is kept as ``latest_jpeg``
for the real-time MJPEG stream. In real-time mode a frame already a period late is dropped,
so rendering never holds up the answers the firmware is waiting for.
"""

from __future__ import annotations

import struct
import zlib
from importlib import resources

import cv2

from groundstation.pinhole import load_calibration
from hil.autopilot import Autopilot
from hil.copter import Quadcopter
from hil.drone_camera import DroneCameraRenderer, RobotTop
from hil.scenario import Scenario
from hil.world import DevicePort, World
from link.pty import PtyPort

OWNER = "drone"
AUTOPILOT_PERIOD_S = 0.01
JPEG_QUALITY = 85


def default_calibration() -> str:
    return str(resources.files("hil").joinpath("data/drone_camera.yaml"))


class DroneRig:
    def __init__(self, world: World, scenario: Scenario) -> None:
        self.world = world
        cal = load_calibration(scenario.drone_calibration or default_calibration())
        self.autopilot = Autopilot(copter=Quadcopter(north_m=scenario.drone_y_m,
                                                     east_m=scenario.drone_x_m))
        self.renderer = DroneCameraRenderer(cal, scenario.obstacles,
                                            zlib.crc32(f"drone:{world.seed}".encode()))
        self.mavlink = DevicePort(OWNER, "mavlink", PtyPort(), None,
                                  consumer=self.autopilot.receive)
        self.video = DevicePort(OWNER, "video", PtyPort(), None)
        world.add_ports([self.mavlink, self.video])
        self.latest_jpeg: bytes | None = None
        self.frames = 0
        self.dropped_frames = 0
        self._period_s = 1.0 / scenario.drone_fps
        self._leader = scenario.leader.name
        self._followers = [f.name for f in scenario.followers]
        world.every(AUTOPILOT_PERIOD_S, self._tick)
        world.every(1.0 / scenario.drone_fps, self._frame)

    @property
    def ports(self) -> dict[str, DevicePort]:
        return {"mavlink": self.mavlink, "video": self.video}

    def _tick(self, now_s: float) -> None:
        self.autopilot.tick(now_s)
        out = self.autopilot.take_output()
        if out:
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
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self.latest_jpeg = jpeg.tobytes()
            self.frames += 1
            self.video.write(struct.pack("<I", len(self.latest_jpeg)) + self.latest_jpeg)
