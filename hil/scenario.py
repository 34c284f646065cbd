"""Scenarios: TOML files naming the site, the robots, the radio, the noise, the operator's
waypoints and formation changes, the seed and the duration. ``load("paper")`` finds the
built-in one; any other argument is a path. Errors name the file, the key and what was
expected."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from agc.hil import formation
from agc.hil.attacker import AttackerSpec
from agc.hil.device_faults import DEVICES, KINDS, DeviceFault
from agc.hil.plant import Obstacle


class ScenarioError(ValueError):
    pass


@dataclass(frozen=True)
class Restart:
    robot: str
    t_s: float
    down_s: float = 1.0
    """How long the robot stays without its firmware before the harness starts it again."""


@dataclass(frozen=True)
class RobotSpec:
    name: str
    role: str
    robot_id: int
    x_m: float
    y_m: float
    heading_rad: float
    addr16: int
    config: dict = field(default_factory=dict)
    """Extra robot-config tables (e.g. {"follower": {"theta0_rad": -0.52}})."""


@dataclass(frozen=True)
class FormationChange:
    t_s: float
    robot: str
    z0_m: float
    theta0_rad: float


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    text: str
    seed: int
    duration_s: float
    robots: tuple[RobotSpec, ...]
    waypoints: tuple[tuple[float, float], ...]
    obstacles: tuple[Obstacle, ...] = ()
    site_extent_m: tuple[float, float, float, float] = (-6.0, -6.0, 16.0, 10.0)
    """The mapped ground (east min, north min, east max, north max): the drone camera's
    texture, and where the ground station accepts waypoints."""
    formation_changes: tuple[FormationChange, ...] = ()
    radio_loss: float = 0.0
    radio_range_full_m: float = 30.0
    radio_range_max_m: float = 100.0
    range_noise_m: float = 0.01
    bearing_noise_rad: float = math.radians(0.5)
    camera_fps: float = 60.0
    camera_render: str = "opencv"
    """"opencv" renders and segments each frame; "geometric" projects the markers only."""
    pixel_noise_dn: float = 4.0
    lighting: float = 1.0
    settle_s: float = 5.0
    stop_on_collision: bool = False
    drone: bool = False
    """Put the drone (emulated ArduCopter and its camera) in the world."""
    drone_x_m: float = 0.0
    drone_y_m: float = 0.0
    drone_calibration: str = ""
    drone_fps: float = 30.0
    ground_station: bool = False
    """Run ``agc-gs run`` in the loop (needs the drone); the scripted operator then clicks."""
    gs_altitude_m: float = 8.0
    attacker: AttackerSpec | None = None
    """An attacker's radio on the air (``hil/attacker.py``), or none."""
    blackouts_s: tuple[tuple[float, float], ...] = ()
    """Radio blackouts, (start, end) in seconds: every frame on the air is lost."""
    restarts: tuple[Restart, ...] = ()
    """Firmware processes killed (SIGKILL) and started again during the run."""
    device_faults: tuple[DeviceFault, ...] = ()
    """Devices that send garbage or freeze (``hil/device_faults.py``)."""
    mavlink_loss: float = 0.0
    """Probability that each 10 ms burst of MAVLink, either way, is lost."""

    @property
    def leader(self) -> RobotSpec:
        return next(r for r in self.robots if r.role == "leader")

    @property
    def followers(self) -> list[RobotSpec]:
        return sorted((r for r in self.robots if r.role == "follower"), key=lambda r: r.robot_id)


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def get(self, table: dict, key: str, kind, where: str, default=None):
        if key not in table:
            if default is None:
                raise ScenarioError(f"{self.source}: {where}: missing key {key!r}")
            return default
        value = table[key]
        kinds = (int, float) if kind is float else kind
        if isinstance(value, bool) and kind is not bool or not isinstance(value, kinds):
            raise ScenarioError(f"{self.source}: {where}.{key}: expected {kind.__name__}, "
                                f"got {value!r}")
        return value


def _robot(r: _Reader, i: int, t: dict) -> RobotSpec:
    where = f"robot[{i}]"
    role = r.get(t, "role", str, where)
    if role not in ("leader", "follower"):
        raise ScenarioError(f"{r.source}: {where}.role: expected leader or follower")
    config = {k: v for k, v in t.items() if isinstance(v, dict)}
    return RobotSpec(r.get(t, "name", str, where), role, r.get(t, "robot_id", int, where, 0),
                     r.get(t, "x_m", float, where), r.get(t, "y_m", float, where),
                     math.radians(r.get(t, "heading_deg", float, where, 0.0)),
                     r.get(t, "addr16", int, where), config)


def _choice(r: _Reader, table: dict, key: str, options: tuple[str, ...], default: str) -> str:
    value = r.get(table, key, str, "noise", default)
    if value not in options:
        raise ScenarioError(f"{r.source}: noise.{key}: expected one of {', '.join(options)}, "
                            f"got {value!r}")
    return value


def parse(text: str, source: str) -> Scenario:
    try:
        data = formation.expand(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    except formation.FormationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    r = _Reader(source)
    robots = tuple(_robot(r, i, t) for i, t in enumerate(data.get("robot", [])))
    if sum(x.role == "leader" for x in robots) != 1:
        raise ScenarioError(f"{source}: robot: expected exactly one leader")
    names = [x.name for x in robots]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{source}: robot: names must be unique")
    op = data.get("operator", {})
    wps = r.get(op, "waypoints", list, "operator")
    if not wps or not all(isinstance(w, list) and len(w) == 2 for w in wps):
        raise ScenarioError(f"{source}: operator.waypoints: expected [[x_m, y_m], ...]")
    site, radio, noise = data.get("site", {}), data.get("radio", {}), data.get("noise", {})
    drone, gs = data.get("drone", {}), data.get("ground_station", {})
    obstacles = tuple(Obstacle(*map(float, o)) for o in r.get(site, "obstacles", list, "site", []))
    changes = tuple(FormationChange(r.get(c, "t_s", float, "formation_change"),
                                    r.get(c, "robot", str, "formation_change"),
                                    r.get(c, "z0_m", float, "formation_change"),
                                    math.radians(r.get(c, "theta0_deg", float,
                                                       "formation_change")))
                    for c in data.get("formation_change", []))
    for c in changes:
        if c.robot not in names:
            raise ScenarioError(f"{source}: formation_change.robot: no robot {c.robot!r}")
    return Scenario(
        name=r.get(data, "name", str, "top level", Path(source).stem), source=source, text=text,
        seed=r.get(data, "seed", int, "top level", 1),
        duration_s=r.get(data, "duration_s", float, "top level", 600.0), robots=robots,
        waypoints=tuple((float(x), float(y)) for x, y in wps), obstacles=obstacles,
        site_extent_m=tuple(map(float, r.get(site, "extent_m", list, "site",
                                             [-6.0, -6.0, 16.0, 10.0]))),
        formation_changes=changes, radio_loss=r.get(radio, "loss", float, "radio", 0.0),
        radio_range_full_m=r.get(radio, "range_full_m", float, "radio", 30.0),
        radio_range_max_m=r.get(radio, "range_max_m", float, "radio", 100.0),
        range_noise_m=r.get(noise, "range_m", float, "noise", 0.01),
        bearing_noise_rad=math.radians(r.get(noise, "bearing_deg", float, "noise", 0.5)),
        camera_fps=r.get(noise, "camera_fps", float, "noise", 60.0),
        camera_render=_choice(r, noise, "camera_render", ("opencv", "geometric"), "opencv"),
        pixel_noise_dn=r.get(noise, "pixel_noise_dn", float, "noise", 4.0),
        lighting=r.get(noise, "lighting", float, "noise", 1.0),
        settle_s=r.get(op, "settle_s", float, "operator", 5.0),
        stop_on_collision=r.get(site, "stop_on_collision", bool, "site", False),
        drone=r.get(drone, "enabled", bool, "drone", False),
        drone_x_m=r.get(drone, "x_m", float, "drone", 0.0),
        drone_y_m=r.get(drone, "y_m", float, "drone", 0.0),
        drone_calibration=r.get(drone, "calibration", str, "drone", ""),
        drone_fps=r.get(drone, "fps", float, "drone", 30.0),
        ground_station=r.get(gs, "enabled", bool, "ground_station", False),
        gs_altitude_m=r.get(gs, "altitude_m", float, "ground_station", 8.0),
        attacker=_attacker(r, data.get("attacker"), names, source),
        blackouts_s=tuple((r.get(b, "t_s", float, "blackout"),
                           r.get(b, "t_s", float, "blackout") +
                           r.get(b, "duration_s", float, "blackout"))
                          for b in data.get("blackout", [])),
        restarts=_restarts(r, data.get("restart", []), names, source),
        device_faults=_device_faults(r, data.get("device_fault", []), robots, source),
        mavlink_loss=r.get(drone, "mavlink_loss", float, "drone", 0.0))


def _device_faults(r, tables: list, robots, source: str) -> tuple[DeviceFault, ...]:
    roles = {x.name: x.role for x in robots}
    out = []
    for t in tables:
        f = DeviceFault(r.get(t, "robot", str, "device_fault"),
                        r.get(t, "device", str, "device_fault"),
                        r.get(t, "kind", str, "device_fault"),
                        r.get(t, "t_s", float, "device_fault"),
                        r.get(t, "bytes", int, "device_fault", 64),
                        r.get(t, "duration_s", float, "device_fault", 2.0))
        if f.robot not in roles:
            raise ScenarioError(f"{source}: device_fault.robot: no robot {f.robot!r}")
        if f.device not in DEVICES or f.kind not in KINDS:
            raise ScenarioError(f"{source}: device_fault: device one of {DEVICES}, kind one "
                                f"of {KINDS}")
        if f.device == "camera" and roles[f.robot] != "follower":
            raise ScenarioError(f"{source}: device_fault: {f.robot} has no camera")
        if f.kind == "freeze" and f.device == "radio":
            raise ScenarioError(f"{source}: device_fault: a radio cannot freeze here")
        out.append(f)
    return tuple(out)


def _restarts(r, tables: list, names: list[str], source: str) -> tuple[Restart, ...]:
    out = tuple(Restart(r.get(t, "robot", str, "restart"), r.get(t, "t_s", float, "restart"),
                        r.get(t, "down_s", float, "restart", 1.0)) for t in tables)
    for x in out:
        if x.robot not in names:
            raise ScenarioError(f"{source}: restart.robot: no robot {x.robot!r}")
        if x.down_s <= 0 or x.t_s <= 0:
            raise ScenarioError(f"{source}: restart: expected t_s > 0 and down_s > 0")
    return out


def _attacker(r, table, names: list[str], source: str) -> AttackerSpec | None:
    if table is None:
        return None
    spec = AttackerSpec(start_s=r.get(table, "start_s", float, "attacker", 5.0),
                        rate_hz=r.get(table, "rate_hz", float, "attacker", 10.0),
                        replay_delay_s=r.get(table, "replay_delay_s", float, "attacker", 2.0),
                        target=r.get(table, "target", str, "attacker", "leader"))
    if spec.target not in names:
        raise ScenarioError(f"{source}: attacker.target: no robot {spec.target!r}")
    if spec.rate_hz <= 0:
        raise ScenarioError(f"{source}: attacker.rate_hz: expected > 0")
    return spec


def with_ground_station(scenario: Scenario, on: bool) -> Scenario:
    """The ground station (and so the drone it flies) in the loop, or neither: then the
    scripted operator sends (d, alpha) straight to the leader, as in the paper's own runs."""
    return dataclasses.replace(scenario, drone=on, ground_station=on)


def load(name_or_path: str) -> Scenario:
    builtin = resources.files("agc.hil.scenarios").joinpath(f"{name_or_path}.toml")
    if "/" not in name_or_path and not name_or_path.endswith(".toml") and builtin.is_file():
        return parse(builtin.read_text(), f"{name_or_path} (built-in)")
    try:
        text = Path(name_or_path).read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {name_or_path}: {exc.strerror}") from None
    return parse(text, name_or_path)
