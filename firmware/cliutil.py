"""What every agc command line shares. Standard library only, so the firmware can use it.

A number enters through an argparse type from here, so it is checked where it enters: a
value that is not a number, not finite or out of range is refused by the parser, in one line
that names the option, the range and the value (``agc-gs: error: argument --d: expected a
number from 0 to 1000 m, got 'nan'``), with exit status 2, before anything starts.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import NoReturn


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one clear line (``PROG: error: ...``) and exit 2,
    instead of argparse's usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _range_text(lo: float, hi: float, unit: str, above: bool, show: Callable[[float], str],
                what: str) -> str:
    unit = f" {unit}" if unit else ""
    if above and hi == math.inf:
        return f"{what} above {show(lo)}{unit}"
    if above:
        return f"{what} above {show(lo)} and at most {show(hi)}{unit}"
    if hi == math.inf:
        return f"{what} of at least {show(lo)}{unit}"
    return f"{what} from {show(lo)} to {show(hi)}{unit}"


def _shown(v: float) -> str:
    """Whole numbers in full (2592000, not 2.592e+06), others to 6 significant digits."""
    v = float(v)
    return str(int(v)) if math.isfinite(v) and v.is_integer() and abs(v) < 1e15 else f"{v:g}"


def number(lo: float = -math.inf, hi: float = math.inf, unit: str = "", *,
           above: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite float with ``lo <= x <= hi`` (``lo < x`` with
    ``above``); NaN, infinities and anything out of range are refused, naming the range."""
    expected = _range_text(lo, hi, unit, above, _shown, "a number")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (value > lo if above else value >= lo) and value <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


def integer(lo: int, hi: int, unit: str = "", *, hex_range: bool = False) -> Callable[[str], int]:
    """An argparse ``type``: a whole number ``lo <= n <= hi``, written in decimal or as
    ``0x`` hex (``0o``, ``0b`` too); the range is shown in hex with ``hex_range``."""
    digits = 2 if hi <= 0xFF else 4 if hi <= 0xFFFF else 8

    def show(v: float) -> str:
        return f"0x{int(v):0{digits}X}" if hex_range else str(int(v))

    expected = _range_text(lo, hi, unit, False, show, "an integer")

    def parse(text: str) -> int:
        try:
            value = int(text.strip().replace("_", ""), 0)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = "integer"
    return parse


def one_of(values: tuple[int, ...], unit: str = "") -> Callable[[str], int]:
    """An argparse ``type``: one of ``values`` (whole numbers, such as a UART's rates)."""
    expected = f"one of {', '.join(map(str, values))}{f' {unit}' if unit else ''}"

    def parse(text: str) -> int:
        try:
            value = int(text.strip(), 0)
        except ValueError:
            value = None
        if value not in values:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = "one_of"
    return parse


ADDR16 = integer(0, 0xFFFD, hex_range=True)
"""A robot's or station's 16-bit radio address (0xFFFE is the XBee's "none", 0xFFFF
broadcast)."""
PORT_NUMBER = integer(0, 65535)
"""A TCP or UDP port (0: any free one, where that means something)."""

