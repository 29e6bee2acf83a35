"""``hexagcs tune`` end to end."""

import json

import pytest

from hexagcs import paramfile
from hexagcs.cli import main

THESIS_ARGS = ["--num", "0.0003662", "8.649", "--den", "1", "4.303", "0.6024"]
# A pole at -1e300 rad/s and a gain of 1e300: a LinAlgError, or with --kp an "as flown" of inf.
HUGE_ARGS = ["--num", "1e300", "1e300", "--den", "1e-300", "1", "1"]


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_thesis_case(capsys):
    rc, out, err = run(capsys, "--json", "tune", *THESIS_ARGS, "--pole=-2+4j", "--m", "3")
    assert rc == 0, err
    res = json.loads(out)
    assert [float(f"{res[k]:.3g}") for k in ("KP", "KI", "KD")] == [5.02, 13.9, 0.659]
    assert sorted(round(p[0], 6) for p in res["poles"]) == [-6.0, -2.0, -2.0]
    assert res["closed_loop"]["den"] == pytest.approx([1, 10, 44, 120], rel=1e-6)
    assert res["margins"]["gm_db"] is None  # infinite
    assert res["margins"]["pm_deg"] == pytest.approx(55.4, abs=0.5)
    assert set(res["step"]) == {"rise_s", "overshoot_pct", "settling_s"}
    assert res["warnings"] == []
    assert res["nearest_zeros"][0]["distance"] == pytest.approx(2.31, abs=0.01)
    assert res["params"]["ATC_RAT_RLL_P"] == pytest.approx(res["KP"])


def test_model_file_gains_file_and_plots(tmp_path, capsys):
    model = tmp_path / "pitch.json"
    model.write_text(
        json.dumps(
            {
                "axis": "pitch",
                "continuous": {"num": [0.0003662, 8.649], "den": [1, 4.303, 0.6024], "delay": 0.02},
            }
        )
    )
    gains = tmp_path / "pitch.param"
    rc, out, err = run(
        capsys,
        "tune",
        str(model),
        "--pole=-2+4j",
        "--gains",
        str(gains),
        "--out",
        str(tmp_path / "fig"),
    )
    assert rc == 0, err
    assert "KP " in out and "checks: no warnings" in out
    params = paramfile.load(gains)
    # the rate gains and the angle P designed around their closed loop
    rate = [f"ATC_RAT_PIT_{s}" for s in ("D", "I", "IMAX", "MU", "P", "SPP", "SPW")]
    assert sorted(params) == ["ATC_ANG_PIT_P", *rate]
    angle = json.loads((tmp_path / "fig" / "tune_pitch.json").read_text())["angle"]
    assert params["ATC_ANG_PIT_P"] == pytest.approx(angle["p"]) and angle["pm_deg"] >= 30.0
    assert angle["designed"]["overshoot_pct"] <= 4.0 + 1e-6
    assert f"angle: ATC_ANG_PIT_P {angle['p']:.3g} 1/s" in out
    assert params["ATC_RAT_PIT_P"] < 5.0  # the delay lowers KP (5.02 without)
    header = gains.read_text().splitlines()[:3]
    assert all(line.startswith("# ") for line in header) and "lambda = -2" in header[2]
    assert len(list((tmp_path / "fig").glob("tune_pitch_*.png"))) == 5
    assert json.loads((tmp_path / "fig" / "tune_pitch.json").read_text())["axis"] == "pitch"


def test_strict_refuses_with_exit_4(tmp_path, capsys):
    gains = tmp_path / "g.param"
    argv = ["tune", *THESIS_ARGS, "--pole=-2+4j", "--delay", "0.1", "--gains", str(gains)]
    rc, out, err = run(capsys, *argv, "--strict")
    assert rc == 4 and "phase margin" in err and len(err.strip().splitlines()) == 1
    assert not gains.exists()
    rc, out, err = run(capsys, *argv)
    assert rc == 0 and "warning: phase margin" in out and gains.exists()


@pytest.mark.parametrize(
    "argv, code",
    [
        (["tune", *THESIS_ARGS, "--pole=abc"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2"], 2),
        (["tune", "--pole=-2+4j"], 2),
        (["tune", "missing.json", "--pole=-2+4j"], 5),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--delay", "0.3"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--kp", "nan"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--kp", "inf"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--kp=-inf"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--m", "nan"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--rate", "1e9"], 2),
        (["tune", *THESIS_ARGS, "--pole=-2+4j", "--rate", "1e-9"], 2),
        (["tune", *HUGE_ARGS, "--pole=-2+4j"], 2),
        (["tune", *HUGE_ARGS, "--pole=-2+4j", "--kp", "1"], 2),
        (["tune", "--num", "1", "--den", "1e-9", "1", "--pole=-2+4j"], 2),
    ],
)
def test_errors_are_one_line_with_exit_code(capsys, argv, code):
    rc, out, err = run(capsys, *argv)
    assert rc == code and err.startswith("hexagcs: ") and len(err.strip().splitlines()) == 1


def test_bad_model_file(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"axis": "roll"}')
    rc, _, err = run(capsys, "tune", str(bad), "--pole=-2+4j")
    assert rc == 5 and "continuous" in err


def test_model_file_that_cannot_be_tuned(tmp_path, capsys):
    bad = tmp_path / "huge.json"
    bad.write_text(json.dumps({"axis": "roll", "continuous": {
        "num": [1e300, 1e300], "den": [1e-300, 1, 1], "delay": 0.0}}))  # fmt: skip
    rc, _, err = run(capsys, "tune", str(bad), "--pole=-2+4j")
    assert rc == 5 and str(bad) in err and len(err.strip().splitlines()) == 1


def test_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "--pole" in out and "ATC_OUT_MAX in %" in out
