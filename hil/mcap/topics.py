"""The recording's topics, one place for both profiles, the layout and the tests.

Names are ROS 2 names (letters, digits, ``_`` and ``/``): a robot named otherwise has the
rest replaced by ``_`` (``ros_name``).
"""

from __future__ import annotations

import re

SITE = "/site"
TF = "/tf"
DISTANCES = "/distances"
RADIO = "/radio/frames"
EVENTS = "/events"
LOG = "/log"
ROSOUT = "/rosout"
MAVLINK_DIRECTIONS = ("from_drone", "to_drone")
DRONE_CAMERA = "drone/camera"


def ros_name(name: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return out if out[:1].isalpha() else f"n{out}"


def pose(body: str) -> str:
    return f"/{ros_name(body)}/pose"


def telemetry(robot: str) -> str:
    return f"/{ros_name(robot)}/telemetry"


def formation(robot: str) -> str:
    return f"/{ros_name(robot)}/formation"


def camera(robot: str) -> str:
    """A follower camera's name: its frame id and its topics' prefix."""
    return f"{ros_name(robot)}/camera"


def image(cam: str) -> str:
    return f"/{cam}/image"


def calibration(cam: str) -> str:
    return f"/{cam}/calibration"


def blocks(robot: str) -> str:
    return f"/{camera(robot)}/blocks"


def image_annotations(robot: str) -> str:
    return f"/{camera(robot)}/annotations"


def mavlink(direction: str) -> str:
    return f"/mavlink/{direction}"
