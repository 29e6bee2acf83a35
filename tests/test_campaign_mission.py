"""Mission files: the shipped ones load; bad ones fail with file, line and field."""

from pathlib import Path

import pytest

from hexagcs.campaigns.mission import MissionError, load_mission, parse_mission

MISSIONS = Path(__file__).parent.parent / "missions"

GOOD = """
[mission]
name = "t"
path = "onboard"
rate_hz = 50
angle_limit_deg = 25

[[manoeuvre]]
name = "a"
axis = "roll"
input = "angle"
signal = "chirp"
amplitude = 10
f_start_hz = 0.2
f_stop_hz = 4.0
duration_s = 30
"""


@pytest.mark.parametrize("name", ["thesis_sim", "thesis_sim_output", "real_flight", "smoke"])
def test_shipped_missions_load(name):
    m = load_mission(MISSIONS / f"{name}.toml")
    assert m.manoeuvres and m.flight_s > 0
    assert {x.use for x in m.manoeuvres} == {"estimation", "validation"}


def test_thesis_sim_matches_table_5_1():
    m = load_mission(MISSIONS / "thesis_sim.toml")
    chirps = {x.axis: x for x in m.manoeuvres if x.signal == "chirp"}
    assert m.rate_hz == 50
    assert (chirps["roll"].f_start_hz, chirps["roll"].f_stop_hz) == (0.1, 5.0)
    assert chirps["yaw"].f_stop_hz == 2.0 and chirps["yaw"].input == "rate"
    assert all(
        c.duration_s == 300 and c.noise == 0.1 and c.amplitude == 15 for c in chirps.values()
    )
    assert 15 * 60 < m.flight_s < 17 * 60


def test_smoke_is_short():
    assert load_mission(MISSIONS / "smoke.toml").flight_s < 20


def _err(text):
    with pytest.raises(MissionError) as e:
        parse_mission(text, Path("bad.toml"))
    return str(e.value)


def test_good_parses():
    assert parse_mission(GOOD, Path("x.toml")).manoeuvres[0].sid_axis == 1


def test_unknown_axis_names_line_and_field():
    msg = _err(GOOD.replace('axis = "roll"', 'axis = "rol"'))
    assert "bad.toml:10:" in msg and "unknown axis 'rol'" in msg


def test_amplitude_above_angle_limit():
    msg = _err(GOOD.replace("amplitude = 10", "amplitude = 30"))
    assert "bad.toml:13:" in msg and "above the angle limit" in msg


def test_stop_frequency_above_quarter_of_rate():
    msg = _err(GOOD.replace("f_stop_hz = 4.0", "f_stop_hz = 20.0"))
    assert "bad.toml:15:" in msg and "quarter of the logging rate" in msg


def test_overlapping_segments():
    text = (
        GOOD
        + """
[[manoeuvre]]
name = "b"
axis = "pitch"
input = "angle"
signal = "doublet"
amplitude = 10
start_s = 10
"""
    )
    msg = _err(text)
    assert "overlapping" in msg and "bad.toml:24:" in msg


def test_unknown_field_and_wrong_type_and_pilot_path():
    msg = _err(GOOD.replace("duration_s = 30", "duration_s = 30\ncolour = 1"))
    assert "unknown field 'colour'" in msg and "bad.toml:17:" in msg
    msg = _err(GOOD.replace("amplitude = 10", 'amplitude = "ten"'))
    assert "'amplitude' must be a number" in msg
    msg = _err(
        GOOD.replace('path = "onboard"', 'path = "pilot"').replace(
            'input = "angle"', 'input = "output"'
        )
    )
    assert "pilot path" in msg


def test_yaw_angle_refused_and_syntax_error():
    msg = _err(GOOD.replace('axis = "roll"', 'axis = "yaw"'))
    assert "yaw has no angle loop" in msg
    assert "bad.toml" in _err("[mission\nname=1")


def test_every_problem_reported_at_once():
    msg = _err(
        GOOD.replace("amplitude = 10", "amplitude = 30").replace(
            "f_stop_hz = 4.0", "f_stop_hz = 20.0"
        )
    )
    assert msg.startswith("2 problems")
