"""The operator's waypoints: given as image pixels, anchored to the ground at the moment they
are given (so they stay put when the drone moves), served one at a time as (d, alpha) from
the leader's pose. Pure."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from agc.groundstation.pinhole import Calibration, bearing_in_robot_frame, pixels_to_ground


@dataclass(frozen=True)
class Waypoint:
    id: int
    x_m: float
    y_m: float
    u_px: float
    v_px: float


class WaypointQueue:
    def __init__(self) -> None:
        self.pending: list[Waypoint] = []
        self.reached: list[Waypoint] = []
        self._ids = itertools.count(1)

    def add_ground(self, x_m: float, y_m: float, u_px: float = float("nan"),
                   v_px: float = float("nan")) -> Waypoint:
        wp = Waypoint(next(self._ids), x_m, y_m, u_px, v_px)
        self.pending.append(wp)
        return wp

    def add_pixel(self, cal: Calibration, u_px: float, v_px: float, drone_east_m: float,
                  drone_north_m: float, height_m: float, yaw_rad: float) -> Waypoint:
        """A click on the image, anchored to the ground plane ``height_m`` below the camera."""
        (de, dn), = pixels_to_ground(cal, np.array([[u_px, v_px]]), height_m, yaw_rad)
        return self.add_ground(drone_east_m + de, drone_north_m + dn, u_px, v_px)

    @property
    def current(self) -> Waypoint | None:
        return self.pending[0] if self.pending else None

    def command(self, leader_xy_m: tuple[float, float],
                heading_rad: float) -> tuple[int, float, float] | None:
        """(waypoint id, d_m, alpha_rad) of the current waypoint from the leader's axle."""
        wp = self.current
        if wp is None:
            return None
        d, alpha = bearing_in_robot_frame(leader_xy_m, heading_rad, (wp.x_m, wp.y_m))
        return wp.id, d, alpha

    def mark_reached(self, waypoint_id: int) -> bool:
        """The leader reports ``waypoint_id`` reached: advance if it is the current one."""
        if self.current is not None and self.current.id == waypoint_id:
            self.reached.append(self.pending.pop(0))
            return True
        return False

    def move(self, waypoint_id: int, x_m: float, y_m: float, u_px: float = float("nan"),
             v_px: float = float("nan")) -> bool:
        """Move a pending waypoint (the operator dragged it); False if there is none."""
        for i, w in enumerate(self.pending):
            if w.id == waypoint_id:
                self.pending[i] = Waypoint(w.id, x_m, y_m, u_px, v_px)
                return True
        return False

    def remove(self, waypoint_id: int) -> bool:
        before = len(self.pending)
        self.pending = [w for w in self.pending if w.id != waypoint_id]
        return len(self.pending) != before
