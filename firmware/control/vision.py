"""The follower's camera geometry: range and bearing of the leader's marker from a colour
blob and the pan angle, and the pan servo's tracking step. Pure.

The marker is a ball (or upright cylinder) of diameter D on a mast at the leader's axle
centre, so its apparent width does not depend on the view direction: z = f D / w_px, with f
the focal length in pixels. Bearing: the pan angle plus the blob's angular offset from the
image centre, CCW positive (a blob left of centre, smaller x, is at a larger bearing).
Not modelled: lens distortion, the tilt's effect on range (the mast is at camera height).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CameraModel:
    width_px: int
    height_px: int
    hfov_rad: float
    marker_diameter_m: float

    @property
    def focal_px(self) -> float:
        return (self.width_px / 2.0) / math.tan(self.hfov_rad / 2.0)

    def offset_rad(self, x_px: float) -> float:
        """Angle of image column x from the optical axis, CCW positive."""
        return math.atan2(self.width_px / 2.0 - x_px, self.focal_px)

    def range_m(self, blob_width_px: float) -> float:
        return self.focal_px * self.marker_diameter_m / max(blob_width_px, 1e-6)

    def range_bearing(self, x_px: float, blob_width_px: float,
                      pan_rad: float) -> tuple[float, float]:
        """(z, theta) of the marker from the camera, in the follower's frame."""
        return self.range_m(blob_width_px), pan_rad + self.offset_rad(x_px)


@dataclass(frozen=True)
class PanTracker:
    """Moves the pan towards the blob: a fraction ``gain`` of its angular offset per step,
    within the pan limits; without a blob, sweeps between the limits to reacquire."""

    gain: float
    pan_limit_rad: float
    sweep_rate_radps: float

    def track(self, pan_rad: float, blob_offset_rad: float) -> float:
        return self.clamp(pan_rad + self.gain * blob_offset_rad)

    def sweep(self, pan_rad: float, direction: int, dt_s: float) -> tuple[float, int]:
        """One sweep step; returns (new pan, new direction +1/-1)."""
        pan = pan_rad + direction * self.sweep_rate_radps * dt_s
        if abs(pan) >= self.pan_limit_rad:
            return self.clamp(pan), -direction
        return pan, direction

    def clamp(self, pan_rad: float) -> float:
        return max(-self.pan_limit_rad, min(self.pan_limit_rad, pan_rad))


def servo_position(pan_rad: float, range_rad: float = math.pi / 2) -> int:
    """Pixy2 servo position (0-1000, 500 centred) for a pan angle; +range_rad at 1000."""
    return max(0, min(1000, round(500 + 500 * pan_rad / range_rad)))


def servo_angle_rad(position: int, range_rad: float = math.pi / 2) -> float:
    return (position - 500) / 500 * range_rad
