"""The root of the ground station's exceptions (``agc.link.errors`` holds the whole tree)."""

from __future__ import annotations

from agc.link.errors import AgcError


class GroundStationError(AgcError):
    """A calibration, video source, site map, waypoint or request the ground station
    refuses."""
