"""Trust on the air, in the HIL world: an attacker's radio replays captured commands and
forges its own through the whole paper mission; the robots accept none of them."""

from importlib import resources

import pytest

pytest_plugins = ["agc.hil.testing"]
pytestmark = pytest.mark.slow


def _attacked_paper() -> str:
    paper = resources.files("agc.hil.scenarios").joinpath("paper.toml").read_text()
    # the followers' cameras projected, not rendered: the radio is what is under test
    paper = paper.replace('camera_render = "opencv"', 'camera_render = "geometric"')
    return paper + ('\n[attacker]\nstart_s = 3.0\nrate_hz = 10.0\nreplay_delay_s = 2.0\n'
                    'target = "leader"\n')


def test_replayed_and_forged_commands_are_all_rejected_and_the_mission_completes(agc_team):
    result = agc_team("attacked.toml", text=_attacked_paper(), ground_station=False)
    s = result.summary
    assert s["stop_reason"] == "mission complete"
    assert s["waypoints"]["reached"] == 5 and s["collisions"] == 0
    attack, rejected = s["attacker"], s["rejected"]["leader"]
    assert set(attack["sent"]) == {"replay", "unauthenticated", "wrong_key", "altered_tag"}
    assert min(attack["sent"].values()) > 100  # a mission's worth of attack at 10 Hz
    # every attack frame the leader's radio acknowledged reached its firmware and was
    # rejected, each for its own reason (a frame can arrive with its acknowledgement lost, so
    # up to every frame sent): none was accepted
    sent, delivered = attack["sent"], attack["delivered"]
    assert delivered["replay"] <= rejected["replay"] <= sent["replay"]
    assert delivered["wrong_key"] + delivered["altered_tag"] <= rejected["bad_tag"] <= \
        sent["wrong_key"] + sent["altered_tag"]
    assert delivered["unauthenticated"] <= rejected["malformed"] <= sent["unauthenticated"]
    assert rejected["unknown_sender"] == 0
    # the forged waypoint (id 999) never became the leader's
    rows = (result.run_dir / "telemetry.csv").read_text().splitlines()
    head = rows[0].split(",")
    wp = head.index("waypoint_id")
    assert all(r.split(",")[wp] != "999" for r in rows[1:])
    log = (result.run_dir / "leader.log").read_text()
    assert "rejected messages: bad_tag" in log
    secret = (result.run_dir / "team.key").read_text().split()[2]
    for record in ("leader.log", "summary.json", "events.json", "telemetry.csv"):
        assert secret not in (result.run_dir / record).read_text()  # the key is no record
