"""The leader's ground pose from a sighting, the calibration and the drone's pose. Pure."""

from __future__ import annotations

import math

import numpy as np

from agc.groundstation.detect import LeaderSighting
from agc.groundstation.pinhole import Calibration, pixels_to_ground

ROBOT_TOP_M = 0.35
"""Height of the markers above the ground: the plane the pinhole model cuts."""


def leader_pose(cal: Calibration, sighting: LeaderSighting, drone_east_m: float,
                drone_north_m: float, altitude_m: float, yaw_rad: float, pitch_rad: float = 0.0,
                roll_rad: float = 0.0) -> tuple[float, float, float]:
    """(x_m east, y_m north, heading_rad CCW from east) of the leader's axle centre.
    Roll and pitch are zero for a gimballed camera; the drone's ATTITUDE for a fixed one."""
    pts = np.array([sighting.body_px, sighting.head_px])
    body, head = pixels_to_ground(cal, pts, altitude_m - ROBOT_TOP_M, yaw_rad, pitch_rad,
                                  roll_rad)
    x, y = drone_east_m + body[0], drone_north_m + body[1]
    heading = math.atan2(head[1] - body[1], head[0] - body[0])
    return x, y, heading
