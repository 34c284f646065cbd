"""The drone's downward camera, rendered with OpenCV from the copter's pose.

The camera is gimballed: it looks straight down whatever the copter's roll and pitch, with
the top of the image towards the copter's nose (so the ground station passes zero roll and
pitch to the pinhole model). Intrinsics and lens distortion come from an OpenCV calibration
file. Each frame: the site's ground (a seeded concrete texture with painted 1 m lines, the
obstacles' footprints) warped by the ground-to-image homography, each robot drawn at its
top's height (a dark body and its coloured discs: the leader's red body disc on the axle
centre and blue disc R_h at L ahead; each follower its own colour), then the lens distortion
applied with a remap, then optional sensor noise and motion blur.

Not modelled: obstacle heights (they are drawn as footprints), shadows, exposure, vignetting,
rolling shutter.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agc.groundstation.pinhole import Calibration, ground_to_pixels
from agc.hil.plant import Obstacle

MAP_PX_PER_M = 40.0
NOISE_FRAMES = 6
ROBOT_TOP_M = 0.35
BODY_RADIUS_M = 0.22
DISC_RADIUS_M = 0.08
HEAD_RADIUS_M = 0.06
LEADER_BODY_BGR = (30, 30, 210)
LEADER_HEAD_BGR = (210, 60, 20)
FOLLOWER_BGR = ((40, 190, 40), (20, 200, 220), (200, 40, 200))


@dataclass(frozen=True)
class RobotTop:
    x_m: float
    y_m: float
    heading_rad: float
    leader: bool
    index: int = 0


class DroneCameraRenderer:
    def __init__(self, cal: Calibration, obstacles: tuple[Obstacle, ...], seed: int,
                 extent_m: tuple[float, float, float, float] = (-6.0, -6.0, 16.0, 10.0),
                 noise_dn: float = 3.0, offset_l_m: float = 0.18) -> None:
        self.cal, self.noise_dn, self.offset_l_m = cal, noise_dn, offset_l_m
        self.rng = np.random.default_rng(seed)
        self.x0, self.y0, self.x1, self.y1 = extent_m
        self.ground = self._ground_map(obstacles)
        w, h = cal.width_px, cal.height_px
        grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float32),
                                    np.arange(h, dtype=np.float32)), axis=-1).reshape(-1, 1, 2)
        ideal = cv2.undistortPoints(grid, cal.camera_matrix, cal.distortion,
                                    P=cal.camera_matrix).reshape(h, w, 2)
        # the lens's remap in OpenCV's fixed-point form: a third faster than float maps,
        # within 1/32 px
        self.map_xy, self.map_frac = cv2.convertMaps(ideal[..., 0].copy(), ideal[..., 1].copy(),
                                                     cv2.CV_16SC2)
        self._ideal = Calibration(cal.camera_matrix, np.zeros((1, 5)), w, h)
        # sensor noise from a seeded bank, as two saturating planes (cv2.add/subtract are fast)
        bank = [np.rint(self.rng.normal(0, noise_dn, (h, w, 3))) for _ in range(NOISE_FRAMES)]
        self._noise_up = [np.clip(n, 0, 255).astype(np.uint8) for n in bank]
        self._noise_down = [np.clip(-n, 0, 255).astype(np.uint8) for n in bank]

    def _ground_map(self, obstacles) -> np.ndarray:
        w = round((self.x1 - self.x0) * MAP_PX_PER_M)
        h = round((self.y1 - self.y0) * MAP_PX_PER_M)
        noise = self.rng.normal(0, 6, (h // 4 + 1, w // 4 + 1)).astype(np.float32)
        base = 120 + cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC)
        img = cv2.merge([np.clip(base * k, 0, 255).astype(np.uint8) for k in (1.0, 1.02, 1.05)])
        for x in np.arange(np.ceil(self.x0), self.x1):
            cv2.line(img, (self._mx(x), 0), (self._mx(x), h - 1), (160, 165, 170), 1)
        for y in np.arange(np.ceil(self.y0), self.y1):
            cv2.line(img, (0, self._my(y)), (w - 1, self._my(y)), (160, 165, 170), 1)
        for ob in obstacles:
            cv2.rectangle(img, (self._mx(ob.x_min_m), self._my(ob.y_max_m)),
                          (self._mx(ob.x_max_m), self._my(ob.y_min_m)), (70, 75, 80), -1)
        return img

    def _mx(self, x: float) -> int:
        return round((x - self.x0) * MAP_PX_PER_M)

    def _my(self, y: float) -> int:
        return round((self.y1 - y) * MAP_PX_PER_M)

    def render(self, cam_east_m: float, cam_north_m: float, altitude_m: float, yaw_rad: float,
               robots: list[RobotTop], blur_px: int = 0) -> np.ndarray:
        """The frame (BGR) seen from the camera at that ground position, altitude and yaw
        (heading from north, clockwise)."""
        cal = self.cal
        corners_m = np.array([[self.x0, self.y1], [self.x1, self.y1], [self.x1, self.y0],
                              [self.x0, self.y0]])
        corners_map = np.array([[0, 0], [self.ground.shape[1], 0],
                                [self.ground.shape[1], self.ground.shape[0]],
                                [0, self.ground.shape[0]]], np.float32)
        rel = corners_m - (cam_east_m, cam_north_m)
        corners_img = ground_to_pixels(self._ideal, rel, altitude_m, yaw_rad).astype(np.float32)
        hom = cv2.getPerspectiveTransform(corners_map, corners_img)
        ideal = cv2.warpPerspective(self.ground, hom, (cal.width_px, cal.height_px),
                                    borderValue=(90, 95, 100))
        for robot in sorted(robots, key=lambda r: r.leader):
            self._draw_robot(ideal, robot, cam_east_m, cam_north_m, altitude_m, yaw_rad)
        frame = cv2.remap(ideal, self.map_xy, self.map_frac, cv2.INTER_LINEAR)
        if blur_px > 1:
            frame = cv2.blur(frame, (blur_px, 1))
        if self.noise_dn > 0:
            k = int(self.rng.integers(len(self._noise_up)))
            frame = cv2.subtract(cv2.add(frame, self._noise_up[k]), self._noise_down[k])
        return frame

    def _draw_robot(self, img, robot: RobotTop, ce, cn, alt, yaw) -> None:
        h = alt - ROBOT_TOP_M
        scale = self.cal.camera_matrix[0, 0] / h
        ahead = (robot.x_m + self.offset_l_m * np.cos(robot.heading_rad),
                 robot.y_m + self.offset_l_m * np.sin(robot.heading_rad))
        body, head = ground_to_pixels(self._ideal, np.array([[robot.x_m - ce, robot.y_m - cn],
                                                              [ahead[0] - ce, ahead[1] - cn]]),
                                      h, yaw)
        _circle(img, body, BODY_RADIUS_M * scale, (45, 45, 50))
        if robot.leader:
            _circle(img, body, DISC_RADIUS_M * scale, LEADER_BODY_BGR)
            _circle(img, head, HEAD_RADIUS_M * scale, LEADER_HEAD_BGR)
        else:
            _circle(img, body, DISC_RADIUS_M * scale,
                    FOLLOWER_BGR[robot.index % len(FOLLOWER_BGR)])


def _circle(img, centre, radius_px: float, bgr) -> None:
    cv2.circle(img, (round(centre[0] * 16), round(centre[1] * 16)),
               max(1, round((radius_px - 0.5) * 16)), bgr, -1, cv2.LINE_AA, 4)
