"""Robot parameters: paper defaults, and clear errors naming the file, key and expectation."""

import math

import pytest

from agc.firmware.params import ConfigError, load, parse


def test_defaults_are_the_paper_scenario():
    p = parse('[robot]\nrole = "follower"\nrobot_id = 2\n'
              '[follower]\ntheta0_rad = -0.5235987755982988\n')
    assert (p.follower.z0_m, p.follower.z0_star_m, p.follower.forecast_steps) == (0.8, 0.82, 20)
    assert p.follower.theta0_rad == pytest.approx(-math.pi / 6)
    assert (p.leader.gain_k_per_s, p.leader.offset_l_m, p.leader.watchdog_s) == (0.1, 0.18, 0.2)
    assert p.scheduler.rate_hz == 100 and p.radio.min_backoff_exponent == 3
    assert len(p.digest) == 12


@pytest.mark.parametrize("text,message", [
    ('[robot]\nrole = "boss"\n', '[robot] expected "leader" or "follower"'),
    ("[leader]\n", "missing section [robot]"),
    ('[robot]\nrole = "leader"\n[leadr]\n', "unknown section [leadr]"),
    ('[robot]\nrole = "leader"\n[leader]\nK = 1\n', "[leader] unknown key 'K'"),
    ('[robot]\nrole = "leader"\n[leader]\nwatchdog_s = "fast"\n',
     "[leader] watchdog_s: expected float"),
    ('[robot]\nrole = "leader"\n[follower]\nz0_star_m = 0.7\n', "0 < z0 < z0* < z1"),
    ('[robot]\nrole = "leader"\n[motors]\naddress = 0x10\n', "0x80-0x87"),
    ('[robot]\nrole = "leader"\n[radio]\naddr16 = true\n', "expected int"),
    ('[robot\n', "not valid TOML"),
])
def test_errors_name_file_key_and_expectation(text, message):
    with pytest.raises(ConfigError) as err:
        parse(text, "robot.toml")
    assert str(err.value).startswith("robot.toml: ") and message in str(err.value)


def test_load_reads_a_file_and_reports_a_missing_one(tmp_path):
    path = tmp_path / "leader.toml"
    path.write_text('[robot]\nrole = "leader"\nname = "L1"\n')
    assert load(path).robot.name == "L1"
    with pytest.raises(ConfigError, match="cannot read config"):
        load(tmp_path / "nope.toml")
