"""Finding the robots' top markers in a drone frame. Pure (frames in, pixels out).

The leader carries a red disc on its axle centre and a blue disc R_h at L ahead; each follower
a disc of its own colour (in teams of up to three; larger teams carry tags: ``tags.py``).
Each colour is thresholded in HSV and its connected components measured (area, sub-pixel
centroid). The leader is the largest red blob with a blue blob
within the expected distance; its heading in the image points from red to blue. To keep the
per-frame cost small, a detector that saw the leader searches a window around the last
position first, and the whole frame only when the window comes up empty.

Not modelled: partial occlusion (a half-covered disc biases its centroid), markers of the
same colour from another team.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

HSV_RANGES = {
    "red": (((0, 120, 70), (10, 255, 255)), ((170, 120, 70), (180, 255, 255))),
    "blue": (((100, 120, 70), (130, 255, 255)),),
    "green": (((45, 100, 60), (80, 255, 255)),),
    "yellow": (((20, 100, 80), (35, 255, 255)),),
    "magenta": (((140, 100, 60), (165, 255, 255)),),
}
FOLLOWER_COLOURS = ("green", "yellow", "magenta")
COLOUR_TEAM_MAX = len(FOLLOWER_COLOURS)
"""Teams of more followers carry ArUco tags instead of colours (``tags.py``)."""
MIN_AREA_PX = 6


@dataclass(frozen=True)
class Blob:
    u: float
    v: float
    area: float


@dataclass(frozen=True)
class LeaderSighting:
    body_px: tuple[float, float]
    head_px: tuple[float, float]
    confidence: float
    """1.0 for two clean discs of the expected size ratio; lower when sizes disagree."""

    @property
    def heading_image_rad(self) -> float:
        """Direction from body to head in the image (u right, v down), atan2(-dv, du)."""
        return math.atan2(-(self.head_px[1] - self.body_px[1]), self.head_px[0] - self.body_px[0])


def blobs(frame_bgr: np.ndarray, colour: str, x0: int = 0, y0: int = 0,
          hsv: np.ndarray | None = None) -> list[Blob]:
    """Blobs of ``colour`` in ``frame_bgr`` (a window at x0, y0 of the image), largest first;
    ``hsv``: the frame already converted (to convert once for several colours)."""
    if hsv is None:
        hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
    ranges = _BOUNDS[colour]
    mask = cv2.inRange(hsv, *ranges[0])
    for lo, hi in ranges[1:]:
        mask = cv2.bitwise_or(mask, cv2.inRange(hsv, lo, hi))
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = [Blob(c[0] + x0, c[1] + y0, float(s[cv2.CC_STAT_AREA]))
           for s, c in zip(stats[1:n].tolist(), centroids[1:n].tolist(), strict=True)
           if s[cv2.CC_STAT_AREA] >= MIN_AREA_PX]
    return sorted(out, key=lambda b: -b.area)


_BOUNDS = {colour: [(np.array(lo, np.uint8), np.array(hi, np.uint8)) for lo, hi in ranges]
           for colour, ranges in HSV_RANGES.items()}


class LeaderDetector:
    """Stateful: remembers where it last saw the leader, for the search window (``window_px``
    either side: at 8 m the leader moves under a pixel a frame, and a miss falls back to the
    whole frame)."""

    def __init__(self, window_px: int = 40) -> None:
        self.window_px = window_px
        self.last: LeaderSighting | None = None
        self.full_searches = 0
        self.window_searches = 0

    def detect(self, frame_bgr: np.ndarray) -> LeaderSighting | None:
        """The leader's two markers, or None ("not seen")."""
        if self.last is not None:
            self.window_searches += 1
            u, v = self.last.body_px
            h, w = frame_bgr.shape[:2]
            x0, y0 = max(0, int(u) - self.window_px), max(0, int(v) - self.window_px)
            x1, y1 = min(w, int(u) + self.window_px), min(h, int(v) + self.window_px)
            found = self._find(frame_bgr[y0:y1, x0:x1], x0, y0)
            if found is not None:
                self.last = found
                return found
        self.full_searches += 1
        self.last = self._find(frame_bgr, 0, 0)
        return self.last

    @staticmethod
    def _find(frame, x0: int, y0: int) -> LeaderSighting | None:
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        reds, blues = blobs(frame, "red", x0, y0, hsv), blobs(frame, "blue", x0, y0, hsv)
        for red in reds:
            r_red = math.sqrt(red.area / math.pi)
            best = None
            for blue in blues:
                dist = math.hypot(blue.u - red.u, blue.v - red.v)
                # R_h is 0.18 m ahead of an 0.08 m disc: about 2.25 radii, allow 1.3-3.5
                if 1.3 * r_red < dist < 3.5 * r_red and (best is None or blue.area > best.area):
                    best = blue
            if best is not None:
                ratio = best.area / red.area
                confidence = max(0.0, 1.0 - abs(ratio - (0.06 / 0.08) ** 2) / 0.5625)
                return LeaderSighting((red.u, red.v), (best.u, best.v), confidence)
        return None


def follower_blobs(frame_bgr: np.ndarray, count: int) -> list[Blob | None]:
    """The largest blob of each follower's colour, or None where it is not seen."""
    out: list[Blob | None] = []
    hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
    for colour in FOLLOWER_COLOURS[:count]:
        found = blobs(frame_bgr, colour, hsv=hsv)
        out.append(found[0] if found else None)
    return out
