"""The paper scenario's TOML, for mission tests that change a part of it: its route cut
short (a mission as long as the assertion needs, with the turns it needs), its followers'
cameras projected instead of rendered (when the image is not what is under test), and
tables appended."""

from __future__ import annotations

import re
from importlib import resources

PAPER_ROUTE = "[[3.5, 0.0], [3.5, 3.5], [6.0, 3.5], [6.0, -0.2], [9.5, -0.2]]"
THREE_WAYPOINTS = "[[3.5, 0.0], [3.5, 3.5], [6.0, 3.5]]"
"""The paper's route to its third waypoint: two of its sharp turns, 128 s instead of 218 s."""
TWO_WAYPOINTS = "[[3.5, 0.0], [3.5, 3.5]]"
"""The paper's first two waypoints: one sharp turn."""


def paper_text(extra: str = "", *, route: str = PAPER_ROUTE, geometric: bool = False) -> str:
    """The built-in ``paper`` scenario with ``route`` as its waypoints, its followers'
    cameras projected when ``geometric``, and ``extra`` appended."""
    text = resources.files("agc.hil.scenarios").joinpath("paper.toml").read_text()
    assert f"waypoints = {PAPER_ROUTE}" in text, "the paper scenario's route moved"
    text = re.sub(r"(?m)^waypoints = .*$", f"waypoints = {route}", text)
    if geometric:
        assert 'camera_render = "opencv"' in text
        text = text.replace('camera_render = "opencv"', 'camera_render = "geometric"')
    return text + extra
