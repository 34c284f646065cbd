"""Robot parameters from a TOML file, one file per robot, validated on load.

Sections and keys are the dataclasses below; every key has a default (the `paper` values of
PAPER-NOTES) except ``robot.role``. Unknown sections or keys, wrong types and values out of
range raise ``ConfigError`` naming the file, the key and what was expected.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path


class ConfigError(ValueError):
    pass


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise ValueError(what)


@dataclass(frozen=True)
class RobotSection:
    role: str = ""
    robot_id: int = 0
    name: str = ""

    def __post_init__(self) -> None:
        _check(self.role in ("leader", "follower"), 'expected "leader" or "follower"')
        _check(0 <= self.robot_id <= 255, "expected 0-255")


@dataclass(frozen=True)
class RadioSection:
    addr16: int = 0x0010
    ground_station_addr16: int = 0x0001
    baud: int = 115200
    min_backoff_exponent: int = 3
    """RN set at boot: the XBee default 0 makes senders that start together collide."""
    telemetry_rate_hz: float = 10.0

    def __post_init__(self) -> None:
        _check(0 <= self.addr16 < 0xFFFE and 0 <= self.ground_station_addr16 < 0xFFFE,
               "expected 16-bit addresses below 0xFFFE")
        _check(0 <= self.min_backoff_exponent <= 3, "expected RN 0-3")
        _check(self.telemetry_rate_hz > 0, "expected a rate > 0")


@dataclass(frozen=True)
class MotorsSection:
    address: int = 0x80
    baud: int = 38400
    wheel_radius_m: float = 0.0975
    track_m: float = 0.381
    counts_per_rev: int = 500 * 4 * 38
    """Quadrature counts per wheel turn (500-line encoder, x4, 38:1 gear)."""
    max_wheel_speed_mps: float = 1.2
    serial_timeout_s: float = 0.5
    reply_timeout_s: float = 0.02

    def __post_init__(self) -> None:
        _check(0x80 <= self.address <= 0x87, "expected a packet serial address 0x80-0x87")
        _check(self.wheel_radius_m > 0 and self.track_m > 0 and self.counts_per_rev > 0,
               "expected positive geometry")
        _check(0.1 <= self.serial_timeout_s <= 25.5, "expected 0.1-25.5 s")

    @property
    def metres_per_count(self) -> float:
        return 2 * math.pi * self.wheel_radius_m / self.counts_per_rev


@dataclass(frozen=True)
class LeaderSection:
    gain_k_per_s: float = 0.1
    offset_l_m: float = 0.18
    u_max_mps: float = 0.4
    r_max_radps: float = 1.0
    reached_m: float = 0.05
    watchdog_s: float = 0.2

    def __post_init__(self) -> None:
        _check(self.gain_k_per_s > 0 and self.offset_l_m > 0, "expected K > 0 and L > 0")
        _check(self.u_max_mps > 0 and self.r_max_radps > 0, "expected positive limits")
        _check(self.watchdog_s > 0 and self.reached_m > 0, "expected positive times/distances")


@dataclass(frozen=True)
class FollowerSection:
    camera_offset_l_m: float = 0.18
    z0_m: float = 0.80
    theta0_rad: float = math.pi / 6
    z0_star_m: float = 0.82
    z1_m: float = 1.2
    gain_k_initial_per_s: float = 0.5
    beta_per_s2: float = 1.0
    gain_k_min_per_s: float = 0.1
    gain_k_max_per_s: float = 10.0
    des_gamma_z: float = 0.2
    des_lambda_z: float = 0.02
    des_gamma_theta: float = 0.2
    des_lambda_theta: float = 0.02
    forecast_steps: int = 20
    u_max_mps: float = 0.8
    r_max_radps: float = 2.0
    exact_linearising: bool = False
    marker_signature: int = 1
    marker_diameter_m: float = 0.10
    camera_hfov_rad: float = math.radians(60)
    pan_limit_rad: float = math.pi / 2
    pan_gain: float = 0.5
    sweep_rate_radps: float = 1.0
    target_lost_s: float = 0.2

    def __post_init__(self) -> None:
        _check(0 < self.z0_m < self.z0_star_m < self.z1_m, "expected 0 < z0 < z0* < z1")
        _check(abs(self.theta0_rad) <= math.pi / 2, "expected |theta0| <= pi/2")
        _check(0 < self.gain_k_min_per_s <= self.gain_k_initial_per_s <= self.gain_k_max_per_s,
               "expected K min <= K initial <= K max, all > 0")
        for g in (self.des_gamma_z, self.des_lambda_z, self.des_gamma_theta,
                  self.des_lambda_theta):
            _check(0 <= g <= 1, "expected DES factors in [0, 1]")
        _check(1 <= self.marker_signature <= 7, "expected a colour signature 1-7")
        _check(self.forecast_steps >= 1, "expected m >= 1")


@dataclass(frozen=True)
class SecuritySection:
    authenticate: bool = True
    """Accept only authenticated commands (``docs/security.md``); false is for bench tests
    with tools that cannot sign, and is printed in the banner."""
    key_file: str = ""
    """The team key file (``agc-gs keygen``); ``--key`` on the command line overrides it."""
    senders: tuple[int, ...] = (0x0001,)
    """16-bit addresses whose authenticated commands this robot obeys."""
    replay_state_file: str = ""
    """Where the last accepted counter of each sender is kept across restarts (empty: not
    kept, and the banner says so)."""

    def __post_init__(self) -> None:
        _check(all(0 <= a < 0xFFFE for a in self.senders), "expected 16-bit sender addresses")


@dataclass(frozen=True)
class SchedulerSection:
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        _check(self.rate_hz > 0, "expected a rate > 0")


@dataclass(frozen=True)
class Params:
    robot: RobotSection
    radio: RadioSection = field(default_factory=RadioSection)
    motors: MotorsSection = field(default_factory=MotorsSection)
    leader: LeaderSection = field(default_factory=LeaderSection)
    follower: FollowerSection = field(default_factory=FollowerSection)
    scheduler: SchedulerSection = field(default_factory=SchedulerSection)
    security: SecuritySection = field(default_factory=SecuritySection)
    digest: str = ""
    """sha256 of the file's bytes, first 12 hex digits (for the boot banner and logs)."""


_SECTIONS = {"robot": RobotSection, "radio": RadioSection, "motors": MotorsSection,
             "leader": LeaderSection, "follower": FollowerSection,
             "scheduler": SchedulerSection, "security": SecuritySection}
_TYPES = {"int": int, "float": (int, float), "bool": bool, "str": str,
          "tuple[int, ...]": list}


def _build(cls: type, section: str, table: object, source: str):
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{section}] must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            raise ConfigError(f"{source}: [{section}] unknown key {key!r}; expected one of "
                              f"{', '.join(fields)}")
    for key, value in table.items():
        expected = _TYPES[fields[key].type]
        if isinstance(value, bool) and expected is not bool or not isinstance(value, expected) \
                or expected is list and not all(isinstance(v, int) and not isinstance(v, bool)
                                                for v in value):
            raise ConfigError(f"{source}: [{section}] {key}: expected {fields[key].type}, "
                              f"got {value!r}")
    table = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    try:
        return cls(**table)
    except ValueError as exc:
        bad = ", ".join(f"{k} = {v!r}" for k, v in table.items()) or "defaults"
        raise ConfigError(f"{source}: [{section}] {exc} ({bad})") from None


def parse(text: str, source: str = "<config>") -> Params:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    for name in data:
        if name not in _SECTIONS:
            raise ConfigError(f"{source}: unknown section [{name}]; expected one of "
                              f"{', '.join(_SECTIONS)}")
    if "robot" not in data:
        raise ConfigError(f"{source}: missing section [robot] (role = \"leader\" or "
                          f"\"follower\")")
    sections = {name: _build(cls, name, data.get(name, {}), source)
                for name, cls in _SECTIONS.items()}
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return Params(**sections, digest=digest)


def load(path: str | Path) -> Params:
    """Parameters from a TOML file. Raises ``ConfigError`` with one clear line."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    return parse(text, str(path))
