"""MAVLink 2 signing on a pymavlink codec (``MAVLink.signing``), for both ends: the ground
station's drone client and the emulated autopilot. No I/O.

Each signed packet carries a link id, a 48-bit timestamp (10 µs units since 2015-01-01 UTC)
and the first 6 bytes of SHA-256 over the key and the packet; a receiver drops a packet with
a bad signature, an old timestamp for its stream, or none at all (unless
``allow_unsigned`` lets that message id through, as ArduPilot does for RADIO_STATUS). The
timestamp follows the caller's clock: ``epoch_at_zero_s`` is the Unix time at clock zero
(the wall's for real flights, a fixed date in the lockstep harness, so runs repeat).
``make_codec`` builds either end's codec, with or without a key.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav2

SIGNING_EPOCH_S = 1420070400.0  # 2015-01-01T00:00:00Z
SIM_EPOCH_S = 1767225600.0  # 2026-01-01T00:00:00Z: the lockstep harness's clock zero
RADIO_STATUS = 109


class OutputBuffer:
    """What a codec sends, kept until taken (the codec's "file")."""

    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b

    def take(self) -> bytes:
        out, self.data = bytes(self.data), bytearray()
        return out


def make_codec(sysid: int, compid: int, key32: bytes | None, epoch_at_zero_s: float,
               allow_unsigned=None) -> tuple[mav2.MAVLink, OutputBuffer]:
    """A MAVLink 2 codec writing into a buffer; robust parsing; signed when given a key."""
    out = OutputBuffer()
    mav = mav2.MAVLink(out, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key32 is not None:
        enable(mav, key32, allow_unsigned=allow_unsigned)
        follow_clock(mav, epoch_at_zero_s, 0.0)
    return mav, out


def enable(mav, key32: bytes, link_id: int = 0, allow_unsigned=None) -> None:
    if len(key32) != 32:
        raise ValueError("a MAVLink signing key is 32 bytes")
    s = mav.signing
    s.secret_key, s.link_id, s.sign_outgoing = bytes(key32), link_id, True
    s.allow_unsigned_callback = allow_unsigned


def follow_clock(mav, epoch_at_zero_s: float, now_s: float) -> None:
    """Keep the outgoing timestamp at least the clock's (it only ever increases)."""
    if mav.signing.secret_key is None:
        return
    ts = round((epoch_at_zero_s + now_s - SIGNING_EPOCH_S) * 1e5)
    mav.signing.timestamp = max(mav.signing.timestamp, ts)


def counters(mav) -> dict[str, int]:
    s = mav.signing
    return {"good": s.goodsig_count, "bad_signature": s.badsig_count,
            "unsigned_allowed": s.unsigned_count, "rejected": s.reject_count}
