"""The ground station's trust in telemetry: which robots it takes telemetry from, the
verifier its radio opens telemetry with, and the words its log and page use for what was
refused. Pure: the station's tick feeds it the time and the counts.

With a team key the station takes telemetry only sealed (version 2) by a robot it was told
of: the leader (``--leader``) as robot 0 and each ``--follower ID=ADDR16`` as robot ID, each
telemetry carrying its sender's own id, with a counter above the last taken from that
sender. Everything else is refused and counted by reason (``agc.link.auth.REASONS``);
version-1 telemetry is ``unauthenticated``. Without a key (``--no-auth``) telemetry is taken
as version 1, as before authentication, and sealed telemetry cannot be checked
(``unknown_key``).

The replay state (the last counter per robot) is memory only: the robots' counters only
grow (each keeps its own on disk, ``firmware/security.py``), so a restarted station takes
each robot's next telemetry. Not protected: until a robot's first telemetry after a
station restart is heard, an old telemetry of that robot could be replayed to it once
(``docs/security.md``).
"""

from __future__ import annotations

from collections.abc import Mapping

from agc.firmware.security import ReplayState
from agc.link.auth import TeamKey, TelemetryVerifier

LOG_PERIOD_S = 1.0


def robot_addresses(leader_addr16: int, followers: Mapping[int, int]) -> dict[int, int]:
    """Radio address -> robot id, for the leader (robot 0) and ``followers`` (id -> address)."""
    return {leader_addr16: 0, **{addr16: rid for rid, addr16 in followers.items()}}


def make_verifier(keys: list[TeamKey], robots: Mapping[int, int],
                  replay: ReplayState | None = None) -> TelemetryVerifier | None:
    """The verifier of telemetry under any of ``keys`` (a rotation may leave robots on the
    older key for a while), going on from the last counters ``replay`` kept (``agc-gs run
    --replay-state``; ``SecurityError`` if unreadable); None without keys."""
    if not keys:
        return None
    verifier = TelemetryVerifier(keys, dict(robots))
    if replay is not None:
        verifier.last_counter.update(replay.load())
    return verifier


def describe(counts: Mapping[str, int]) -> str:
    """``bad_tag 3, replay 1``, or ``none``."""
    return ", ".join(f"{r} {n}" for r, n in sorted(counts.items()) if n) or "none"


class RejectionLog:
    """When to log the refused telemetry: on a change of the counts, at most once every
    ``LOG_PERIOD_S`` of the station's clock."""

    def __init__(self) -> None:
        self._logged: dict[str, int] = {}
        self._next_s = 0.0

    def due(self, now_s: float, counts: Mapping[str, int]) -> str | None:
        """The line to log now, or None."""
        if dict(counts) == self._logged or now_s < self._next_s:
            return None
        self._logged, self._next_s = dict(counts), now_s + LOG_PERIOD_S
        return f"telemetry rejected: {describe(counts)}"
