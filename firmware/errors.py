"""The root of the firmware's exceptions (``agc.link.errors`` holds the whole tree)."""

from __future__ import annotations

from agc.link.errors import AgcError


class FirmwareError(AgcError):
    """A robot's config, port, clock, device or key that the firmware cannot use."""
