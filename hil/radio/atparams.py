"""AT parameters of an emulated XBee 802.15.4 module: widths, ranges, defaults. No I/O.

Numeric values travel big-endian at the parameter's full width in AT responses; a set may
send fewer bytes (leading zeros dropped), as the Digi tools do.

Not modelled: ``WR`` writes nothing lasting (there is no flash); ``EE``/``KY`` are stored but
frames on the air are not encrypted; sleep, I/O sampling, and node discovery (``ND``) are
absent and answer "invalid command".
"""

from __future__ import annotations

from dataclasses import dataclass

from agc.link.xbee import AT_INVALID_COMMAND, AT_INVALID_PARAMETER, AT_OK

BAUD_BY_BD = {0: 1200, 1: 2400, 2: 4800, 3: 9600, 4: 19200, 5: 38400, 6: 57600, 7: 115200}
HARDWARE_VERSION = 0x1746  # XB24-Axx: digi-xbee identifies it with VR 10EF as RAW_802_15_4
FIRMWARE_VERSION = 0x10EF
DIGI_OUI_SH = 0x0013A200


@dataclass(frozen=True)
class Param:
    width: int
    low: int
    high: int
    default: int
    writable: bool = True


NUMERIC: dict[str, Param] = {
    "AP": Param(1, 1, 2, 2),
    "MY": Param(2, 0, 0xFFFF, 0),
    "ID": Param(2, 0, 0xFFFF, 0x3332),
    "CH": Param(1, 0x0B, 0x1A, 0x0C),
    "CE": Param(1, 0, 1, 0),
    "BD": Param(4, 0, 0xFFFFFFFF, 7),
    "MM": Param(1, 0, 3, 0),
    "RN": Param(1, 0, 3, 0),
    "RR": Param(1, 0, 6, 0),
    "DH": Param(4, 0, 0xFFFFFFFF, 0),
    "DL": Param(4, 0, 0xFFFFFFFF, 0),
    "PL": Param(1, 0, 4, 4),
    "EE": Param(1, 0, 1, 0),
    "SM": Param(1, 0, 6, 0),
    "A1": Param(1, 0, 0x0F, 0),
    "A2": Param(1, 0, 0x0F, 0),
    "HV": Param(2, 0, 0xFFFF, HARDWARE_VERSION, writable=False),
    "VR": Param(2, 0, 0xFFFF, FIRMWARE_VERSION, writable=False),
    "SH": Param(4, 0, 0xFFFFFFFF, DIGI_OUI_SH, writable=False),
    "SL": Param(4, 0, 0xFFFFFFFF, 0, writable=False),
    "AI": Param(1, 0, 0xFF, 0, writable=False),
    "DB": Param(1, 0, 0xFF, 0, writable=False),
    "EC": Param(2, 0, 0xFFFF, 0),
    "EA": Param(2, 0, 0xFFFF, 0),
}
NI_MAX_LEN = 20
ACTIONS = frozenset(("WR", "AC", "FR", "RE"))


def baud_of(bd: int) -> int:
    """Bits per second for a BD value: 0-7 are the standard rates, larger values the rate."""
    return BAUD_BY_BD.get(bd, bd)


class AtParameters:
    """The parameter store of one module. ``pending`` holds queued (type 09) changes."""

    def __init__(self, **overrides: int | str) -> None:
        self.values: dict[str, int] = {name: p.default for name, p in NUMERIC.items()}
        self.node_id = ""
        self.key = b""
        self.pending: dict[str, bytes] = {}
        for name, value in overrides.items():
            if name == "NI":
                self.node_id = str(value)
            else:
                self.values[name] = int(value)

    def get(self, name: str) -> int:
        return self.values[name]

    def query(self, name: str) -> tuple[int, bytes]:
        """(status, value bytes) for a query of ``name``."""
        if name == "NI":
            return AT_OK, self.node_id.encode("ascii", "replace")
        if name == "KY":
            return AT_OK, b""
        if name in NUMERIC:
            return AT_OK, self.values[name].to_bytes(NUMERIC[name].width, "big")
        return AT_INVALID_COMMAND, b""

    def check(self, name: str, value: bytes) -> int:
        """Status a set of ``name`` to ``value`` would get, without applying it."""
        if name == "NI":
            return AT_OK if len(value) <= NI_MAX_LEN else AT_INVALID_PARAMETER
        if name == "KY":
            return AT_OK if len(value) <= 16 else AT_INVALID_PARAMETER
        param = NUMERIC.get(name)
        if param is None:
            return AT_INVALID_COMMAND
        if not param.writable or len(value) > param.width:
            return AT_INVALID_PARAMETER
        number = int.from_bytes(value, "big")
        if not param.low <= number <= param.high:
            return AT_INVALID_PARAMETER
        if name == "BD" and 7 < number < 0x80:
            return AT_INVALID_PARAMETER
        return AT_OK

    def apply(self, name: str, value: bytes) -> None:
        """Set a value already accepted by ``check``."""
        if name == "NI":
            self.node_id = value.decode("ascii", "replace")
        elif name == "KY":
            self.key = bytes(value)
        else:
            self.values[name] = int.from_bytes(value, "big")
