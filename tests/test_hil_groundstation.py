"""The loop closed: the drone and ``agc-gs run`` in the world with the robots' firmware, in
lockstep; the scripted operator clicks each waypoint on the drone's image."""

import pytest

pytest_plugins = ["hil.testing"]
pytestmark = pytest.mark.slow


def test_paper_mission_with_the_ground_station_in_the_loop(agc_team):
    result = agc_team("paper", ground_station=True)
    s = result.summary
    assert s["stop_reason"] == "mission complete"
    assert s["waypoints"]["reached"] == s["waypoints"]["total"] == 5
    assert s["collisions"] == 0
    for key in ("leader-follower1", "leader-follower2"):
        assert 0.95 <= s["distances_m"][key]["mean"] <= 1.02
    assert s["drone"]["leader_central_fraction"] >= 0.95
    assert s["died"] == {} and s["exit_status"]["groundstation"] == 0
    log = (result.run_dir / "groundstation.log").read_text()
    assert "waypoints reached 5" in log


def test_ground_station_runs_are_bit_identical(agc_team):
    a = agc_team("paper", ground_station=True, duration_s=15)
    b = agc_team("paper", ground_station=True, duration_s=15)
    assert a.summary["trajectory_sha256"] == b.summary["trajectory_sha256"]
    assert (a.run_dir / "air.pcap").read_bytes() == (b.run_dir / "air.pcap").read_bytes()
