"""Which follower is where in the drone's frame, by robot id. Pure but for the tag tracker's
memory of the last frame.

A team of up to three followers is told apart by disc colour (``detect.py``): the i-th
colour is the follower with the i-th smallest robot id, as the harness paints them. A larger
team carries ArUco tags whose ids are the robot ids (``tags.py``).

Not modelled: a team whose followers carry some colours and some tags.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from agc.groundstation.detect import COLOUR_TEAM_MAX, follower_blobs
from agc.groundstation.tags import TagTracker


@dataclass(frozen=True)
class FollowerSighting:
    robot_id: int
    u: float
    v: float
    """The centre of its top's marker, distorted image pixels."""


class FollowerFinder:
    """The team's followers in each frame it is given (``find``); raises ``TagError`` for a
    tagged team with ids that have no tag."""

    def __init__(self, robot_ids: Iterable[int]) -> None:
        self.robot_ids = sorted(set(robot_ids))
        self.by = "tag" if len(self.robot_ids) > COLOUR_TEAM_MAX else "colour"
        """How this team is told apart: "colour" or "tag"."""
        self._tags = TagTracker(self.robot_ids) if self.by == "tag" else None

    def find(self, frame_bgr: np.ndarray) -> dict[int, FollowerSighting]:
        """The followers seen in ``frame_bgr``, by robot id."""
        if self._tags is not None:
            return {rid: FollowerSighting(rid, s.u, s.v)
                    for rid, s in sorted(self._tags.detect(frame_bgr).items())}
        blobs = follower_blobs(frame_bgr, len(self.robot_ids))
        return {rid: FollowerSighting(rid, b.u, b.v)
                for rid, b in zip(self.robot_ids, blobs, strict=True) if b is not None}
