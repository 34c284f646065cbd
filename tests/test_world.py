"""The world builds each robot from its own parameters: a scenario's overrides change the
body and devices the firmware meets, not only the firmware's model of them."""

import math
from importlib import resources

from agc.firmware.params import MotorsSection
from agc.hil.scenario import parse
from agc.hil.world import World

PAPER = resources.files("agc.hil.scenarios").joinpath("paper.toml").read_text()


def _world(tmp_path, text: str) -> World:
    return World(parse(text, "test.toml"), str(tmp_path / "clock.sock"))


def test_motor_overrides_change_the_plant(tmp_path):
    text = PAPER + (  # a table after the last [[robot]] is follower2's
        "\n[robot.motors]\nwheel_radius_m = 0.08\ntrack_m = 0.45\nmax_wheel_speed_mps = 0.6\n")
    world = _world(tmp_path, text)
    try:
        default, changed = MotorsSection(), world.rigs["follower2"].robot
        assert changed.track_m == 0.45 and changed.max_wheel_speed_mps == 0.6
        assert math.isclose(changed.metres_per_count,
                            2 * math.pi * 0.08 / default.counts_per_rev)
        leader = world.rigs["leader"].robot  # untouched robots keep the defaults
        assert leader.track_m == default.track_m
        assert leader.metres_per_count == default.metres_per_count
        changed.set_wheel_speeds(2.0, 2.0)  # the override's limit, not the default's 1.2
        assert changed.left_ref_mps == 0.6
    finally:
        world.close()


def test_camera_overrides_change_the_camera(tmp_path):
    text = PAPER + "camera_offset_l_m = 0.25\ncamera_hfov_rad = 0.9\n"  # follower2's table
    world = _world(tmp_path, text)
    try:
        cam = world.rigs["follower2"].camera
        assert cam.offset_m == 0.25 and cam.hfov_rad == 0.9
        assert world.rigs["follower1"].camera.offset_m == 0.18
    finally:
        world.close()


def test_a_deep_run_directory_still_gets_its_clock_socket(tmp_path, monkeypatch):
    """A run directory deeper than a Unix socket's path allows: the firmware, started in it,
    connects to ``clock.sock`` there as always."""
    import socket

    from agc.hil.master import TimeMaster

    deep = tmp_path / ("d" * 60) / ("e" * 60)
    deep.mkdir(parents=True)
    master = TimeMaster(str(deep / "clock.sock"))
    try:
        monkeypatch.chdir(deep)
        client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        client.connect("clock.sock")
        client.close()
    finally:
        master.close()
    assert not (deep / "clock.sock").exists()


def test_a_followers_config_names_the_scenarios_leader():
    """Its velocity broadcast is taken from the leader's address only: the scenario's."""
    import tomllib

    from agc.hil.launch import robot_config

    scenario = parse(PAPER.replace("addr16 = 0x0010", "addr16 = 0x0020"), "test.toml")
    follower = scenario.followers[0]
    tables = tomllib.loads(robot_config(follower, scenario.leader.addr16))
    assert tables["follower"]["leader_addr16"] == 0x0020
    assert tables["follower"]["theta0_rad"] == follower.config["follower"]["theta0_rad"]
    assert "follower" not in tomllib.loads(robot_config(scenario.leader,
                                                        scenario.leader.addr16))
