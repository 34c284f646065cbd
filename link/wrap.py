"""Counters that wrap: the 16-bit ``seq`` of every message and the 32-bit ``t_ms`` (the
sender's clock in milliseconds, modulo 2**32: it wraps after 49.7 days of uptime). Pure.

Two wrapped values are compared by their difference modulo the counter's size, read as a
signed number (RFC 1982 serial-number arithmetic): ``b`` is after ``a`` when ``b - a`` mod
2**n is in 1 .. 2**(n-1) - 1. So a comparison is right across the wrap as long as the two
values are less than half the counter's range apart (32 767 messages; 24.8 days). What is
not handled: values further apart than that read as the wrong way round (there is no way to
tell from the values alone); ``Unwrapped`` makes a wrapped stream a growing one on the
same assumption, for records and statistics.

Never compare wrapped values with ``<`` or subtract them plainly: 0 is after 65 535.
"""

from __future__ import annotations

SEQ_BITS = 16
T_MS_BITS = 32


def diff(b: int, a: int, bits: int) -> int:
    """``b - a`` on an ``bits``-bit counter, as a signed number in -2**(bits-1) ..
    2**(bits-1) - 1."""
    size = 1 << bits
    d = (b - a) % size
    return d - size if d >= size >> 1 else d


def seq_diff(b: int, a: int) -> int:
    """How many 16-bit sequence numbers ``b`` is after ``a`` (negative: before)."""
    return diff(b, a, SEQ_BITS)


def seq_after(b: int, a: int) -> bool:
    """``b`` is a later 16-bit sequence number than ``a``."""
    return seq_diff(b, a) > 0


def ms_diff(b_ms: int, a_ms: int) -> int:
    """Milliseconds from ``a_ms`` to ``b_ms`` on 32-bit ``t_ms`` stamps (negative: before)."""
    return diff(b_ms, a_ms, T_MS_BITS)


class Unwrapped:
    """A wrapped counter read as the growing number it counts: each value is taken as the
    nearest one to the last (``diff``). The first value is taken as it is."""

    def __init__(self, bits: int) -> None:
        self.bits = bits
        self.value: int | None = None
        self.wraps = 0
        """How many times the wrapped values went past the top and back to zero."""

    def update(self, wrapped: int) -> int:
        if self.value is None:
            self.value = wrapped
            return wrapped
        before = self.value
        self.value = before + diff(wrapped, before % (1 << self.bits), self.bits)
        self.wraps = self.value >> self.bits
        return self.value
