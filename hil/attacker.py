"""An attacker's radio on the air: a 2.4 GHz module on the team's channel and PAN that
records every command it overhears and later sends it again (replay), and sends commands of
its own making (forgery): version-1 commands anyone could send, commands sealed under a key
it guessed, captured commands with their tag altered, and captured commands re-addressed to
another robot. It never has the team key.

What it sent and what the robots' radios acknowledged are counted per kind (an acknowledged
frame reached the robot's firmware, which must then reject it).
"""

from __future__ import annotations

import random
from collections import Counter
from dataclasses import dataclass

from agc.link import auth, messages, xbee
from agc.link.auth import TeamKey

ADDR16 = 0x0666
KINDS = ("replay", "unauthenticated", "wrong_key", "altered_tag")


@dataclass(frozen=True)
class AttackerSpec:
    start_s: float = 5.0
    rate_hz: float = 10.0
    replay_delay_s: float = 2.0
    """Replay only what was captured at least this long ago (the real command has long been
    accepted, so the copy's counter is old)."""
    target: str = "leader"


class Attacker:
    def __init__(self, world, spec: AttackerSpec, target_addr16: int, seed: int,
                 stopped=lambda: False) -> None:
        """``stopped()``: True once the attack should end (the mission completed)."""
        self.world, self.spec, self.target, self.stopped = world, spec, target_addr16, stopped
        self.rng = random.Random(f"attacker:{seed}")
        self.radio = world.add_radio("attacker", ADDR16, self._from_radio)
        self.radio.params.values["RN"] = 3
        self.decoder = xbee.XBeeDecoder(2)
        self.captured: list[tuple[float, int, bytes]] = []
        self.sent: Counter[str] = Counter()
        self.delivered: Counter[str] = Counter()
        self._kind_of: dict[int, str] = {}
        self._frame_id = 0
        self._guess = bytes(self.rng.randrange(256) for _ in range(32))
        self._key_id = 1
        """The team key's id, as the captured commands show it (ids travel in clear)."""
        world.air.sniffers.append(self._sniff)
        world.every(1.0 / spec.rate_hz, self.tick)

    def _sniff(self, frame) -> None:
        p = frame.payload
        if frame.src_addr != ADDR16 and len(p) > 2 and p[0] in messages.COMMAND_TYPES and \
                p[1] == messages.AUTHENTICATED_VERSION and frame.dest_addr == self.target:
            self.captured.append((self.world.events.now_s, frame.dest_addr, p))
            del self.captured[:-500]
            self._key_id = p[2]

    def tick(self, now_s: float) -> None:
        if self.stopped() or now_s < self.spec.start_s:
            return
        kind = KINDS[self.sent.total() % len(KINDS)]
        old = [c for c in self.captured if c[0] <= now_s - self.spec.replay_delay_s]
        if kind in ("replay", "altered_tag") and not old:
            kind = "unauthenticated"
        if kind == "replay":
            payload = self.rng.choice(old)[2]
        elif kind == "altered_tag":
            altered = bytearray(self.rng.choice(old)[2])
            altered[-1 - self.rng.randrange(auth.TAG_BYTES)] ^= 1 + self.rng.randrange(255)
            payload = bytes(altered)
        else:
            forged = messages.WaypointCommand(self.rng.randrange(1 << 16), 0, 999,
                                              messages.WaypointFlags.NONE, 5.0, 1.0)
            payload = messages.encode(forged) if kind == "unauthenticated" else \
                auth.seal(TeamKey(self._key_id, self._guess), 0x0001, 1 << 31, forged)
        self._frame_id = self._frame_id % 255 + 1
        self._kind_of[self._frame_id] = kind
        self.sent[kind] += 1
        self.radio.from_host(xbee.encode(xbee.TxRequest16(self._frame_id, self.target, 0,
                                                          payload)))

    def _from_radio(self, data: bytes) -> None:
        for frame in self.decoder.feed(data):
            if isinstance(frame, xbee.TxStatus) and frame.status == xbee.TX_SUCCESS:
                kind = self._kind_of.pop(frame.frame_id, None)
                if kind is not None:
                    self.delivered[kind] += 1

    def summary(self) -> dict:
        return {"target": self.spec.target, "sent": dict(self.sent),
                "delivered": dict(self.delivered), "sent_total": self.sent.total(),
                "delivered_total": self.delivered.total()}
