"""The pinhole model between the drone camera's pixels and the ground plane. Pure.

Frames: world X east, Y north (PAPER-NOTES); the drone's MAVLink frame is NED. The camera
looks down with the top of the image towards the drone's nose: image x (u, right) is the
body's right, image y (v, down) is the body's backward, the optical axis the body's down, so
the image's v axis is mirrored relative to a Z-up world (the flip PAPER-NOTES warns of).
A ray through pixel (u, v) is undistorted with the calibration (OpenCV's model), turned by the
camera's attitude (yaw, and roll and pitch for a camera fixed to the airframe; zero for a
gimballed one) and cut with the plane ``height_m`` below the camera.

Not modelled: a sloped or uneven ground, rolling shutter, the lever arm between the camera
and the autopilot's position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from agc.groundstation.errors import GroundStationError

# camera axes in body (FRD) axes: x_c = right, y_c = backward, z_c = down
_BODY_FROM_CAMERA = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


class CalibrationError(GroundStationError, ValueError):
    pass


@dataclass(frozen=True)
class Calibration:
    camera_matrix: np.ndarray
    distortion: np.ndarray
    width_px: int
    height_px: int


def load_calibration(path: str | Path) -> Calibration:
    """An OpenCV calibration file (cv2.FileStorage YAML or XML): camera_matrix,
    distortion_coefficients, image_width, image_height."""
    if not Path(path).is_file():
        raise CalibrationError(f"calibration file {path} not found")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        k = fs.getNode("camera_matrix").mat()
        d = fs.getNode("distortion_coefficients").mat()
        w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
    finally:
        fs.release()
    if k is None or k.shape != (3, 3) or d is None or not w or not h:
        raise CalibrationError(f"{path}: needs camera_matrix (3x3), distortion_coefficients, "
                               "image_width and image_height")
    return Calibration(k.astype(float), d.astype(float).reshape(1, -1), int(w), int(h))


def _ned_from_body(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = (math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch),
                              math.cos(roll), math.sin(roll))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def pixels_to_ground(cal: Calibration, pixels: np.ndarray, height_m: float, yaw_rad: float,
                     pitch_rad: float = 0.0, roll_rad: float = 0.0) -> np.ndarray:
    """(N, 2) pixels -> (N, 2) ground offsets from the camera, (east_m, north_m).
    ``yaw_rad`` is the drone's heading from north, clockwise (NED)."""
    pts = np.asarray(pixels, float).reshape(-1, 1, 2)
    norm = cv2.undistortPoints(pts, cal.camera_matrix, cal.distortion).reshape(-1, 2)
    rays_c = np.column_stack([norm, np.ones(len(norm))])
    rays_ned = rays_c @ (_ned_from_body(yaw_rad, pitch_rad, roll_rad) @ _BODY_FROM_CAMERA).T
    t = height_m / rays_ned[:, 2]
    return np.column_stack([t * rays_ned[:, 1], t * rays_ned[:, 0]])  # east, north


def ground_to_pixels(cal: Calibration, offsets_en: np.ndarray, height_m: float,
                     yaw_rad: float, pitch_rad: float = 0.0, roll_rad: float = 0.0) -> np.ndarray:
    """(N, 2) ground offsets (east_m, north_m) from the camera -> (N, 2) distorted pixels."""
    en = np.asarray(offsets_en, float).reshape(-1, 2)
    ned = np.column_stack([en[:, 1], en[:, 0], np.full(len(en), height_m)])
    cam = ned @ (_ned_from_body(yaw_rad, pitch_rad, roll_rad) @ _BODY_FROM_CAMERA)
    px, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                              cal.camera_matrix, cal.distortion)
    return px.reshape(-1, 2)


def bearing_in_robot_frame(robot_en: tuple[float, float], heading_rad: float,
                           target_en: tuple[float, float]) -> tuple[float, float]:
    """(d, alpha) of a ground point from a robot at ``robot_en`` with heading CCW from east."""
    de, dn = target_en[0] - robot_en[0], target_en[1] - robot_en[1]
    return math.hypot(de, dn), math.remainder(math.atan2(dn, de) - heading_rad, math.tau)
