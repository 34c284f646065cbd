"""Launch and lifecycle of one HIL run: the world in this process, every firmware as its own
process started with the command line a robot uses, a run directory that keeps everything.

Each firmware is started in the run directory with stable relative names for its devices
(``dev/leader-radio`` -> the pty slave) and its clock (``clock.sock``), so its log is the same
from run to run. The run ends when the mission completes, at the duration, on Ctrl-C, or when
a process dies; the others are then stopped (SIGTERM, then their last tick is served so they
command their motors to zero) and the record written.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2

from agc.firmware.build import build
from agc.firmware.security import load_keys
from agc.groundstation import mavlink_signing
from agc.groundstation.signing import write_new_key
from agc.hil import device_faults, sim_keys
from agc.hil.attacker import Attacker
from agc.hil.clock import WallClock
from agc.hil.drone.mjpeg import start_mjpeg
from agc.hil.drone.rig import DroneRig, default_calibration
from agc.hil.operator import ScriptedOperator
from agc.hil.pty import PtyPort
from agc.hil.realtime import serve_realtime
from agc.hil.recorder import Recorder
from agc.hil.restarts import Restarter
from agc.hil.scenario import RobotSpec, Scenario, ScenarioError
from agc.hil.tick_profile import TickProfile, process_cpu_s
from agc.hil.world import DevicePort, World
from agc.link.auth import TeamKey, format_key

SHUTDOWN_TIMEOUT_S = 15.0
PROCESS_POLL_S = 0.2
LOG_TAIL_LINES = 8


class RunError(RuntimeError):
    pass


KEY_FILE = "team.key"
MAVLINK_KEY_FILE = "mavlink.key"
COMMAND_SENDERS = (0x0001, 0x0002)
"""The ground station (or the scripted operator in its place) and the scripted operator
beside a ground station: the senders whose commands the robots obey."""


def robot_config(spec: RobotSpec) -> str:
    lines = ["[robot]", f'role = "{spec.role}"', f"robot_id = {spec.robot_id}",
             f'name = "{spec.name}"', "", "[security]", f'key_file = "{KEY_FILE}"',
             f"senders = [{', '.join(f'0x{a:04X}' for a in COMMAND_SENDERS)}]",
             f'replay_state_file = "{spec.name}.replay.json"', "",
             "[radio]", f"addr16 = 0x{spec.addr16:04X}"]
    for table, values in spec.config.items():
        if table == "radio":
            lines += [f"{k} = {v!r}" for k, v in values.items()]
            continue
        lines += ["", f"[{table}]"] + [f"{k} = {_toml(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def firmware_command(spec: RobotSpec, realtime: bool = False,
                     image: Path | None = None) -> list[str]:
    """The robot's own command line; from its built image (``python3 leader.pyz``) or the
    installed package."""
    start = [sys.executable, str(image)] if image else [sys.executable, "-m",
                                                         f"agc.firmware.{spec.role}.main"]
    args = [*start, "--motors",
            f"dev/{spec.name}-motors", "--radio", f"dev/{spec.name}-radio",
            "--config", f"{spec.name}.toml"]
    if not realtime:
        args += ["--clock", "lockstep:unix:clock.sock"]
    if spec.role == "follower":
        args += ["--camera", f"dev/{spec.name}-camera"]
    return args


FINAL_REPORT = re.compile(r"ticks (\d+), overruns (\d+), missed (\d+)")


def final_report(log: Path) -> dict | None:
    """The scheduler counters a firmware printed as it stopped, from its log."""
    try:
        found = FINAL_REPORT.findall(log.read_text())
    except OSError:
        return None
    if not found:
        return None
    ticks, overruns, missed = map(int, found[-1])
    return {"ticks": ticks, "overruns": overruns, "missed": missed}


GS = "groundstation"
GS_RADIO_KEY = "groundstation:radio"
GS_ADDR16 = 0x0001


def _ground_station_ports(world: World) -> DevicePort:
    """The ground station's radio (on the air, as the operator's was) and the port its
    operator's clicks arrive on; returns the clicks port."""
    radio_port = DevicePort(GS, "radio", PtyPort(), None)
    radio = world.add_radio(GS, GS_ADDR16, radio_port.write)
    radio_port.consumer = radio.from_host
    clicks = DevicePort(GS, "clicks", PtyPort(), None)
    world.add_ports([radio_port, clicks])
    world.by_path[GS_RADIO_KEY] = radio_port
    return clicks


def ground_station_command(scenario: Scenario, realtime: bool,
                           ui: str | None = None) -> list[str]:
    """``agc-gs run`` as the harness starts it in the run directory; ``ui``: HOST:PORT of the
    operator's page (else none)."""
    args = [sys.executable, "-m", "agc.groundstation.station", "--radio", f"dev/{GS}-radio",
            "--mavlink", f"dev/{GS}-mavlink", "--video", f"harness:dev/{GS}-video",
            "--clicks", f"dev/{GS}-clicks", "--altitude", repr(scenario.gs_altitude_m),
            "--calib", scenario.drone_calibration or default_calibration(),
            "--leader", f"0x{scenario.leader.addr16:04X}", "--site", "scenario.toml",
            "--key", KEY_FILE, "--mavlink-key", MAVLINK_KEY_FILE]
    for f in scenario.followers:
        args += ["--follower", f"{f.robot_id}=0x{f.addr16:04X}"]
    args += ["--ui", ui] if ui else ["--no-ui"]
    return args if realtime else [*args, "--clock", "lockstep:unix:clock.sock"]


def _link(world: World, run_dir: Path, name: str, port) -> None:
    """dev/NAME in the run directory -> the pty slave; the world knows it by that name too."""
    link_path = run_dir / "dev" / name
    if link_path.is_symlink():
        link_path.unlink()
    os.symlink(port.pty.path, link_path)
    world.alias(f"dev/{name}", port)


class _PageWatch:
    """Sets ``world.ui_url`` when the ground station's log says its page is up (looked at
    twice a second of world time, until then)."""

    LINE = re.compile(r"operator's page at (\S+)")

    def __init__(self, log: Path, world: World) -> None:
        self.log, self.world, self.next_s = log, world, 0.0

    def __call__(self, now_s: float) -> None:
        if self.world.ui_url is not None or now_s < self.next_s:
            return
        self.next_s = now_s + 0.5
        found = self.LINE.search(self.log.read_text()) if self.log.exists() else None
        if found:
            self.world.ui_url = found.group(1)


def _rejected(scenario: Scenario, operator: ScriptedOperator) -> dict:
    """What each robot's radio rejected, by reason, as its last telemetry reported it."""
    out = {}
    for spec in scenario.robots:
        t = operator.telemetry.get(spec.robot_id)
        if t is not None:
            out[spec.name] = {"bad_tag": t.rejected_bad_tag, "replay": t.rejected_replay,
                              "unknown_sender": t.rejected_unknown_sender,
                              "malformed": t.rejected_malformed}
    return out


def _team_key(run_dir: Path, given: Path | None, scenario: Scenario, seed: int,
              realtime: bool) -> TeamKey:
    """The run's team key in ``run_dir/team.key`` (owner-only): the given one; in lockstep
    one derived from the scenario and seed (simulation-only, so runs repeat byte for byte);
    in real time a fresh random one (real-time runs do not repeat anyway)."""
    path = run_dir / KEY_FILE
    if given is not None:
        keys = load_keys(given)
        path.unlink(missing_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write("".join(format_key(k) for k in keys))
        return keys[0]
    return _run_key(path, "team", scenario, seed, realtime)


def _run_key(path: Path, purpose: str, scenario: Scenario, seed: int,
             realtime: bool) -> TeamKey:
    if realtime:
        path.unlink(missing_ok=True)
        return write_new_key(str(path), 1)
    return sim_keys.write_key(path, sim_keys.derived_key(purpose, scenario.name, seed),
                              f"simulation-only {purpose} key of scenario {scenario.name} "
                              f"seed {seed}: anyone can derive it; refused outside lockstep")


def _tail(path: Path) -> str:
    try:
        return "".join(path.read_text().splitlines(keepends=True)[-LOG_TAIL_LINES:])
    except OSError:
        return ""


def run(scenario: Scenario, run_dir: Path, *, seed: int | None = None,
        duration_s: float | None = None, realtime: bool = False, images: bool = False,
        mjpeg_port: int = 0, ui: str | None = None, key_file: Path | None = None,
        on_progress: Callable[[float, World, ScriptedOperator], None] | None = None,
        profile: TickProfile | None = None) -> dict:
    """Run ``scenario`` in lockstep (or paced to the wall clock with ``realtime``); returns
    the summary (also in ``run_dir/summary.json``). With a drone in the scenario, real-time
    runs also serve its camera as MJPEG over HTTP on ``mjpeg_port`` (0: any free port).
    ``ui``: HOST:PORT for the ground station's operator page; a person there is then the
    operator (the scripted one only watches). ``key_file``: the team key to use (copied into
    the run directory); by default a fresh one is made for the run. ``profile``: time the
    world's parts (``hil/tick_profile.py``; the summary's ``world_profile``)."""
    cv2.setNumThreads(1)  # the world's frames are small: OpenCV's threads only spin
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.toml").write_text(scenario.text)
    (run_dir / "dev").mkdir(exist_ok=True)
    duration = scenario.duration_s if duration_s is None else duration_s
    world = World(scenario, str(run_dir / "clock.sock"), (run_dir / "air.pcap").open("wb"), seed)
    if scenario.ground_station and not scenario.drone:
        raise ScenarioError(f"{scenario.source}: ground_station needs [drone] enabled = true")
    if ui and not scenario.ground_station:
        raise ScenarioError("--ui needs the ground station in the loop")
    mavlink_key = None
    if scenario.ground_station:  # the ground station and the drone sign their link
        mavlink_key = _run_key(run_dir / MAVLINK_KEY_FILE, "mavlink", scenario, world.seed,
                               realtime).secret
    # the signing timestamps: the wall's in real time (the ground station's clock is), a fixed
    # date in lockstep (so runs repeat)
    epoch = time.time() if realtime else mavlink_signing.SIM_EPOCH_S
    drone = DroneRig(world, scenario, GS if scenario.ground_station else "drone",
                     mavlink_key, epoch) if scenario.drone else None
    clicks = _ground_station_ports(world) if scenario.ground_station else None
    key = _team_key(run_dir, key_file, scenario, world.seed, realtime)
    faults = device_faults.install(world, scenario.device_faults, world.seed)
    operator = ScriptedOperator(world, scenario, clicks, drone, scripted=ui is None, key=key)
    attacker = None
    if scenario.attacker is not None:
        target = next(r for r in scenario.robots if r.name == scenario.attacker.target)
        attacker = Attacker(world, scenario.attacker, target.addr16, world.seed,
                            lambda: operator.complete_s is not None)
    recorder = Recorder(world, operator)
    built = {role: run_dir / f"{role}.pyz" for role in ("leader", "follower")} if images else {}
    for role, path in built.items():
        build(role, path)
    procs: dict[str, subprocess.Popen] = {}
    video = None
    interrupted = {"flag": False}
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.update(flag=True))
    wall_start = time.monotonic()
    try:
        if drone is not None:
            for name, port in drone.ports.items():
                _link(world, run_dir, f"{drone.owner}-{name}", port)
            if realtime:
                video = start_mjpeg(lambda: drone.latest_jpeg, mjpeg_port)
                world.video_url = f"http://127.0.0.1:{video.server_address[1]}/stream"
        if clicks is not None:
            _link(world, run_dir, f"{GS}-clicks", clicks)
            _link(world, run_dir, f"{GS}-radio", world.by_path[GS_RADIO_KEY])
            log = (run_dir / f"{GS}.log").open("w")
            procs[GS] = subprocess.Popen(ground_station_command(scenario, realtime, ui),
                                         cwd=run_dir, stdout=log, stderr=subprocess.STDOUT)
        commands = {}
        for spec in scenario.robots:
            for name, port in world.rigs[spec.name].ports.items():
                _link(world, run_dir, f"{spec.name}-{name}", port)
            (run_dir / f"{spec.name}.toml").write_text(robot_config(spec))
            log = (run_dir / f"{spec.name}.log").open("w")
            commands[spec.name] = firmware_command(spec, realtime, built.get(spec.role))
            procs[spec.name] = subprocess.Popen(commands[spec.name], cwd=run_dir, stdout=log,
                                                stderr=subprocess.STDOUT)
        if scenario.restarts and realtime:
            raise ScenarioError(f"{scenario.source}: [[restart]] needs lockstep (no --realtime)")
        restarter = Restarter(world, scenario.restarts, run_dir, procs, commands.__getitem__,
                              lambda n: next((p.pid for p in world.master.participants
                                              if p.name == n), None))

        polled = {"at": 0.0}

        def should_stop() -> bool:
            """Ctrl-C, or a process gone (looked for five times a second of wall time: one
            that had connected is noticed at once, by its socket)."""
            if interrupted["flag"]:
                return True
            if time.monotonic() - polled["at"] < PROCESS_POLL_S:
                return False
            polled["at"] = time.monotonic()
            return any(p.poll() is not None for n, p in procs.items()
                       if not restarter.is_down(n))

        world.before_advance = restarter
        page = _PageWatch(run_dir / f"{GS}.log", world) if ui else None

        def progress(now_s: float) -> None:
            if page is not None:
                page(now_s)
            if on_progress:
                on_progress(now_s, world, operator)

        clock = WallClock()
        if profile is not None:
            profile.instrument(world)
        cpu_start_s = time.process_time()
        if realtime:
            serve_realtime(world, clock, duration, should_stop, progress)
        else:
            world.serve(len(procs), duration, should_stop, progress)
        cpu = {"world": time.process_time() - cpu_start_s}
        cpu |= {n: process_cpu_s(p.pid) for n, p in procs.items()}
        if profile is not None:
            profile.stop()
        reason = world.stop_reason or ("interrupted" if interrupted["flag"] else "process died")
        feed_at_stop = drone.feed_frames if drone is not None else None
        died = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
        _shutdown(world, procs, clock if realtime else None)
    finally:
        signal.signal(signal.SIGINT, previous)
        if video is not None:
            video.shutdown()
    wall = time.monotonic() - wall_start
    problems = {n: {"exit_status": code, "log_tail": _tail(run_dir / f"{n}.log")}
                for n, code in died.items()}
    reports = {n: r for n in procs if (r := final_report(run_dir / f"{n}.log")) is not None}
    summary = recorder.write(run_dir, {
        "clock": "realtime" if realtime else "lockstep", "wall_time_s": wall,
        "realtime_factor": world.now_s / wall if wall > 0 else None,
        "stop_reason": reason, "exit_status": {n: p.returncode for n, p in procs.items()},
        "died": problems,
        "drone": None if drone is None else {"frames": drone.frames,
                                             "dropped_frames": drone.dropped_frames,
                                             "feed_frames": drone.feed_frames,
                                             "feed_frames_at_stop": feed_at_stop,
                                             "leader_central_fraction": (
                                                 drone.centred_frames / drone.flying_frames
                                                 if drone.flying_frames else None),
                                             "mode": drone.autopilot.mode,
                                             "mavlink_lost_bursts": drone.mavlink_lost,
                                             "mavlink_signing": mavlink_signing.counters(
                                                 drone.autopilot.mav)
                                             if mavlink_key else None,
                                             "video_url": world.video_url},
        "attacker": None if attacker is None else attacker.summary(),
        "restarts": restarter.record,
        "device_faults": faults,
        "rejected": _rejected(scenario, operator),
        "cpu_s": cpu,
        "world_profile": None if profile is None else profile.report(
            round(world.now_s * 100))}, reports)
    if drone is not None:
        drone.close()
    world.close()
    return summary


def _shutdown(world: World, procs: dict[str, subprocess.Popen],
              clock: WallClock | None) -> None:
    """SIGTERM each firmware, and keep serving it (its last ticks, its motor stop) until it
    exits."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + SHUTDOWN_TIMEOUT_S

    def done() -> bool:
        return time.monotonic() > deadline or all(p.poll() is not None for p in procs.values())

    if clock is None:
        world.drain(done)
    else:
        world.stop_reason = None
        serve_realtime(world, clock, float("inf"), done)
    for p in procs.values():
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
