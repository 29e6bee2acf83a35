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


# Every number of a mission: where GOOD (or its [mission] table) puts it, and its line.
MISSION_NUMBERS = [
    "abort_angle_deg",
    "max_drift_m",
    "gap_s",
    "settle_s",
    "rate_hz",
    "angle_limit_deg",
    "altitude_m",
]
MANOEUVRE_NUMBERS = ["amplitude", "f_start_hz", "f_stop_hz", "duration_s", "fade_s", "start_s"]


def _line_of(text, key):
    return next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith(f"{key} ="))


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e12", "-1e12"])
@pytest.mark.parametrize("key", MISSION_NUMBERS + MANOEUVRE_NUMBERS)
def test_every_number_finite_and_in_range(key, value):
    if any(ln.startswith(f"{key} =") for ln in GOOD.splitlines()):
        text = "\n".join(
            f"{key} = {value}" if ln.startswith(f"{key} =") else ln for ln in GOOD.splitlines()
        )
    elif key in MISSION_NUMBERS:
        text = GOOD.replace('path = "onboard"', f'path = "onboard"\n{key} = {value}')
    else:
        text = GOOD + f"{key} = {value}\n"
    msg = _err(text)
    assert f"bad.toml:{_line_of(text, key)}: {key}: " in msg, msg


def test_nan_abort_angle_cannot_switch_the_abort_off():
    msg = _err(GOOD.replace('path = "onboard"', 'path = "onboard"\nabort_angle_deg = nan'))
    assert "bad.toml:5: abort_angle_deg: must be a finite number" in msg


def test_mission_params_errors_cite_their_own_line(tmp_path):
    text = GOOD.replace(
        "angle_limit_deg = 25",
        'angle_limit_deg = 25\n\n[mission.params]\nLAND_SPEED = 1.0\nSIM_SENS_NOISE = "x"\n'
        "ATC_RAT_RLL_P = nan\nFS_GCS_ENABLE = 0",
    )
    msg = _err(text)
    assert "bad.toml:10: params.SIM_SENS_NOISE: must be a number" in msg, msg
    assert "bad.toml:11: params.ATC_RAT_RLL_P: must be a finite number" in msg
    assert "bad.toml:12: params.FS_GCS_ENABLE: set by the campaign" in msg


def _cli(*argv):
    from hexagcs.cli import main

    return main(list(argv))


def test_check_holds_mission_params_to_the_sitl_registry(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text(
        GOOD.replace(
            "angle_limit_deg = 25",
            "angle_limit_deg = 25\n[mission.params]\nLAND_SPED = 1.0\nLAND_SPEED = 1e9",
        )
    )
    assert _cli("campaign", "check", str(path)) == 5
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert f"{path}:8: params.LAND_SPED: hexa-sitl has no parameter LAND_SPED" in err
    assert "did you mean LAND_SPEED?" in err
    assert f"{path}:9: params.LAND_SPEED: 1e+09 outside" in err


def test_non_utf8_mission_is_one_line(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace('name = "t"', 'name = "t\xe9"').encode("latin-1"))
    assert _cli("campaign", "check", str(path)) == 5
    err = capsys.readouterr().err.strip()
    assert err == f"hexagcs: {path}:3: not UTF-8 text (byte 0xe9); TOML files are UTF-8"


def test_check_with_connect_asks_the_vehicle(start_sitl, tmp_path, capsys):
    sitl = start_sitl()
    sitl.client().close()  # started and answering
    path = tmp_path / "m.toml"
    path.write_text(
        GOOD.replace(
            "angle_limit_deg = 25", "angle_limit_deg = 25\n[mission.params]\nNOT_A_PARAM = 1"
        )
    )
    address = f"udpout:127.0.0.1:{sitl.port}"
    assert _cli("--connect", address, "campaign", "check", str(path)) == 5
    err = capsys.readouterr().err
    assert f"{path}:8: params.NOT_A_PARAM: the vehicle has no parameter NOT_A_PARAM" in err
    path.write_text(
        GOOD.replace(
            "angle_limit_deg = 25", "angle_limit_deg = 25\n[mission.params]\nLAND_SPEED = 1"
        )
    )
    assert _cli("--connect", address, "campaign", "check", str(path)) == 0


def test_px4_fast_flies_its_chirps_together_in_bands_that_never_meet():
    import numpy as np

    from sitl.flight.excitation import chirp_frequency

    m = load_mission(MISSIONS / "px4_quadx_fast.toml")
    assert [[x.name for x in f] for f in m.flights()] == [
        ["roll_rate_chirp", "pitch_rate_chirp", "yaw_rate_chirp"],
        ["roll_rate_doublet", "pitch_rate_doublet", "yaw_rate_doublet"],
    ]
    starts = dict((x.name, s) for x, s in m.schedule())
    assert starts["roll_rate_chirp"] == starts["yaw_rate_chirp"] == 0.0
    assert starts["roll_rate_doublet"] == 6.0 + m.gap_s  # after the longest of the sweep
    assert m.flight_s < 9.0  # against px4_quadx.toml's six flights one after the other
    assert m.flight_s < load_mission(MISSIONS / "px4_quadx.toml").flight_s / 3
    t = np.linspace(0.0, 6.0, 601)
    f = {
        x.axis: chirp_frequency(t, x.f_start_hz, x.f_stop_hz, x.duration_s) for x in m.flights()[0]
    }
    for a, b in (("roll", "pitch"), ("roll", "yaw"), ("pitch", "yaw")):
        assert np.min(np.abs(np.log(f[a] / f[b]))) > np.log(1.15), (a, b)
    assert m.group_of(m.manoeuvres[1])[0] is m.manoeuvres[1]


GROUP = """
[mission]
name = "g"
path = "pilot"
rate_hz = 100

[[manoeuvre]]
name = "r"
group = "s"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 20
f_start_hz = 1
f_stop_hz = 5
duration_s = 4

[[manoeuvre]]
name = "p"
group = "s"
axis = "{axis}"
input = "{input}"
signal = "doublet"
amplitude = 10
{extra}
"""


def test_a_group_is_one_flight_of_rate_references_one_per_axis():
    ok = parse_mission(GROUP.format(axis="pitch", input="rate", extra=""), Path("g.toml"))
    assert [len(f) for f in ok.flights()] == [2]
    assert [s for _, s in ok.schedule()] == [0.0, 0.0]  # together, not overlapping
    msg = _err(GROUP.format(axis="roll", input="rate", extra=""))
    assert "excites roll twice" in msg
    msg = _err(GROUP.format(axis="pitch", input="angle", extra=""))
    assert 'input = "rate" on path = "pilot"' in msg
    msg = _err(GROUP.format(axis="pitch", input="rate", extra="start_s = 3"))
    assert "starts with its first manoeuvre" in msg
    split = GROUP.format(axis="pitch", input="rate", extra="").replace(
        '[[manoeuvre]]\nname = "p"',
        '[[manoeuvre]]\nname = "y"\naxis = "yaw"\ninput = "rate"\nsignal = "doublet"\n'
        'amplitude = 10\n\n[[manoeuvre]]\nname = "p"',
    )
    assert "is split" in _err(split)
