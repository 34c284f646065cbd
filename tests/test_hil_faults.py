"""Faults injected from the scenario, in lockstep: firmware processes killed and started
again mid-mission; radio loss and blackouts. The team stops safely and completes."""

import csv
import math
from importlib import resources

import pytest

pytest_plugins = ["hil.testing"]
pytestmark = pytest.mark.slow
MOTOR_TIMEOUT_S = 0.5  # the firmware's default RoboClaw serial timeout
STOPPING_S = 0.8  # the wheels run down on their first-order response (tau about 0.13 s)


def _paper(extra: str) -> str:
    return resources.files("hil.scenarios").joinpath("paper.toml").read_text() + extra


RESTARTS = """
[[restart]]
robot = "leader"
t_s = 30.0
down_s = 2.0

[[restart]]
robot = "follower1"
t_s = 70.0
down_s = 2.0

[[restart]]
robot = "follower2"
t_s = 110.0
down_s = 2.0
"""


def _speeds(run_dir, name):
    rows = list(csv.DictReader((run_dir / "trajectories.csv").open()))
    out = []
    for a, b in zip(rows, rows[1:], strict=False):
        dt = float(b["t_s"]) - float(a["t_s"])
        d = math.dist((float(a[f"{name}_x_m"]), float(a[f"{name}_y_m"])),
                      (float(b[f"{name}_x_m"]), float(b[f"{name}_y_m"])))
        out.append((float(b["t_s"]), d / dt))
    return out


def test_each_firmware_killed_once_stops_restarts_and_the_mission_completes(agc_team):
    result = agc_team("restarts.toml", text=_paper(RESTARTS), ground_station=False)
    s = result.summary
    assert s["stop_reason"] == "mission complete" and s["collisions"] == 0
    assert s["waypoints"]["reached"] == 5
    assert [r["robot"] for r in s["restarts"]] == ["leader", "follower1", "follower2"]
    for r in s["restarts"]:
        name, killed, back = r["robot"], r["killed_s"], r["restarted_s"]
        # its motor board stopped the wheels within its serial timeout, until the restart
        still = [v for t, v in _speeds(result.run_dir, name)
                 if killed + MOTOR_TIMEOUT_S + STOPPING_S <= t <= back]
        assert still and max(still) < 0.01, name
        assert s["motor_timeouts"][name] >= 1
        log = (result.run_dir / f"{name}.log").read_text()
        before, after = log.split("killed (SIGKILL) by the harness")
        assert f"agc-{'leader' if name == 'leader' else 'follower'}" in before  # kept
        assert "started again by the harness" in after and "image" in after  # booted again
    assert s["exit_status"] == {"leader": 0, "follower1": 0, "follower2": 0}
    rows = (result.run_dir / "telemetry.csv").read_text().splitlines()
    assert any(float(r.split(",")[0]) < 30.0 for r in rows[1:])  # the record before the kill


def test_runs_with_a_restart_repeat_bit_for_bit(agc_team, team_key):
    text = _paper('\n[[restart]]\nrobot = "leader"\nt_s = 8.0\n')
    a = agc_team("r.toml", text=text, ground_station=False, duration_s=15, key_file=team_key)
    b = agc_team("r.toml", text=text, ground_station=False, duration_s=15, key_file=team_key)
    assert a.summary["trajectory_sha256"] == b.summary["trajectory_sha256"]
    assert (a.run_dir / "air.pcap").read_bytes() == (b.run_dir / "air.pcap").read_bytes()
