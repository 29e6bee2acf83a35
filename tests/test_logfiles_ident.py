"""``hexagcs ident FLIGHT.bin|.ulg``: report with provenance, honest warnings, clear errors."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hexagcs.cli import main
from hexagcs.ident.preprocess import IdData
from hexagcs.logfiles import dataflash, load
from hexagcs.logfiles.ident import coherence_warning

DATA = Path(__file__).parent / "data"
AC_REAL = DATA / "arducopter_4.3.7_quad_auto.bin"
AC_SYSID = DATA / "arducopter_sitl_systemid.bin"
PX4_OLD = DATA / "px4_cubeorange_vtol.ulg"


def test_low_rate_log_warns_which_bit_to_set_and_reports_provenance(tmp_path, capsys):
    out = tmp_path / "report"
    rc = main(["ident", str(AC_REAL), "--axis", "roll", "--structure", "arx", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0
    warning = next(line for line in err.splitlines() if "logged at 10 Hz" in line)
    assert "bit 0 (ATTITUDE_FAST) of LOG_BITMASK" in warning and "176126 → 176127" in warning
    report = (out / "report.md").read_text()
    assert "## Log" in report and "ArduCopter 4.3.7 (ArduPilot), frame QUAD/X, CubeOrange" in report
    assert "input `RATE.ROut`" in report and "output `RATE.R` (rad/s)" in report
    assert "ATC_RAT_RLL_P = 0.065" in report and "LOG_BITMASK = 176126" in report
    assert "logged at 10 Hz" in report and "## roll" in report
    assert "zero-phase low-pass at 4 Hz" in report  # the 5 Hz default lowered to 0.4 × 10 Hz
    assert "treat it as a rough model" in err  # an AUTO flight's 10 Hz records fit poorly
    assert (out / "models" / "roll_arx.json").exists()


def test_systemid_log_estimates_on_one_sweep_and_validates_on_the_other(capsys):
    rc = main(["ident", str(AC_SYSID), "--axis", "roll", "--structure", "arx", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    (ax,) = doc["axes"]
    assert (ax["input"], ax["output"]) == ("RATE.ROut", "RATE.R")
    assert ax["estimation"][1] < ax["validation"][0]  # two different sweeps
    assert ax["fs"] == pytest.approx(100.0, rel=2e-3)
    assert doc["log"]["vehicle"] == "ArduCopter" and doc["log"]["frame"] == "HEXA/PLUS"
    (model,) = doc["models"]
    assert model["fit_sim"] > 80.0


def test_a_log_without_flight_is_a_one_line_error(tmp_path, capsys):
    grounded = tmp_path / "grounded.bin"
    log = dataflash.read(AC_REAL, types=())
    dataflash.cut(AC_REAL, grounded, ["RATE", "CTUN"], t0=log.armed[0][1] + 0.5)
    assert dataflash.read(grounded).counts["RATE"] > 100  # records, all after the landing
    assert main(["ident", str(grounded)]) == 5
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and "nothing usable" in err and "no airborne data" in err
    assert out == ""


def test_a_short_px4_flight_is_a_one_line_error(capsys):
    assert main(["ident", str(PX4_OLD), "--axis", "roll"]) == 5
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "airborne for 1.1 s in all" in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--window", "5:1"], "the end must be after the start"),
        (["--window", "0:100"], "not while the vehicle was armed and airborne"),
        (["--input", "RATE.Nope"], "no field RATE.Nope"),
        (["--validate", "x.csv"], "--validate applies to .csv/.npz data"),
    ],
)
def test_bad_log_options_are_one_line_errors(extra, message, capsys):
    rc = main(["ident", str(AC_REAL), "--axis", "roll", *extra])
    err = capsys.readouterr().err
    assert rc != 0 and message in err and err.count("\n") == 1


def test_log_options_refused_for_datasets(tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_text("t,u,y\n0,0,0\n")
    assert main(["ident", str(data), "--window", "1:2"]) == 2
    assert "apply to flight logs" in capsys.readouterr().err


def test_coherence_warning_needs_related_input_and_output():
    rng = np.random.default_rng(5)
    u = rng.standard_normal(600)
    related = np.convolve(u, [0.5, 0.3, 0.1])[:600] + 0.05 * rng.standard_normal(600)
    log = load(AC_REAL, types=())
    for y, warned in ((rng.standard_normal(600), True), (related, False)):
        est = IdData(t=np.arange(600) / 50.0, u=u, y=y, axis="roll")
        w = coherence_warning(log, "roll", SimpleNamespace(est=est, band_hz=(0.1, 5.0)))
        assert (w is not None) == warned
        if warned:
            assert "low input–output coherence" in w and "SYSTEMID" in w


def _rate_times_broken(tmp_path, how: str) -> Path:
    """The SystemID log with the TimeUS of its RATE records from halfway on moved: 30 s
    back (``"backwards"``) or 10^15 µs on (``"jump"``)."""
    buf = np.frombuffer(AC_SYSID.read_bytes(), np.uint8).copy()
    offsets, _, _, _ = dataflash.record_offsets(buf)
    rate = dataflash.read(AC_SYSID, types=("RATE",)).formats["RATE"]
    assert rate.columns[0] == "TimeUS" and rate.format[0] == "Q"
    recs = offsets[buf[offsets + 2] == rate.type_id]
    for off in recs[recs.size // 2 :]:
        t = int(buf[off + 3 : off + 11].view("<u8")[0])
        t = t - 30_000_000 if how == "backwards" else t + 10**15
        buf[off + 3 : off + 11] = np.frombuffer(np.uint64(t).tobytes(), np.uint8)
    out = tmp_path / f"rate_{how}.bin"
    out.write_bytes(buf.tobytes())
    return out


@pytest.mark.parametrize("how", ["backwards", "jump"])
def test_rate_time_stamps_that_run_backwards_or_jump_are_refused(tmp_path, capsys, how):
    """RATE time stamps moved 30 s back or 10^15 µs on halfway (were models with no word
    that time was broken): the log's notes say so, and identification refuses in one line
    with what to do (exit 5); a --window before a jump identifies."""
    bad = _rate_times_broken(tmp_path, how)
    notes = dataflash.read(bad, types=("RATE",)).notes()
    assert any(n.startswith("RATE: time stamps") and "clock is broken" in n for n in notes), notes
    assert not any("clock" in n for n in dataflash.read(AC_SYSID, types=("RATE",)).notes())
    rc = main(["ident", str(bad), "--axis", "roll", "--structure", "arx"])
    out, err = capsys.readouterr()
    assert rc == 5 and err.count("\n") == 1 and out == "", err
    assert "RATE time stamps" in err and "clock is broken" in err
    assert ("another log" if how == "backwards" else "--window") in err
    if how == "jump":
        t = dataflash.read(bad, types=("RATE",)).topic("RATE").t
        at = float(t[np.flatnonzero(np.diff(t) > 3600)[0]])
        rc = main(["ident", str(bad), "--axis", "roll", "--structure", "arx",
                   "--window", f"0:{at:.3f}", "--json"])  # fmt: skip
        assert rc == 0, capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        # nothing in the roll input explains the roll rate: no model beats the mean
        ["--input", "RATE.YOut", "--structure", "oe"],
        # a window too short for both segments at 10 Hz
        ["--window", "1480:1492"],
    ],
)
def test_a_refusal_of_a_low_rate_log_says_which_bit_to_set(args, capsys):
    rc = main(["ident", str(AC_REAL), "--axis", "roll", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 5 and len(err) == 1
    assert "nothing usable in this log for roll" in err[0] or "too little data" in err[0]
    assert "RATE logged at 10 Hz" in err[0]
    assert "bit 0 (ATTITUDE_FAST) of LOG_BITMASK (LOG_BITMASK 176126 → 176127)" in err[0]
