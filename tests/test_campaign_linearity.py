"""The pre-flight amplitude check (hexagcs.campaigns.linearity): the virtual control it
predicts from the vehicle's parameters is the one the headless vehicle flies, the thesis's
campaign is told the amplitudes that stay linear, and the recommended mission passes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hexagcs.autopilots import HexaSitl
from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.linearity import LINEAR_SHARE, check_amplitudes
from hexagcs.campaigns.mission import load_mission, parse_mission
from sitl.params import defaults

MISSIONS = Path(__file__).parent.parent / "missions"

DOUBLET = """
[mission]
name = "d"
rate_hz = 60
[[manoeuvre]]
name = "roll_doublet"
axis = "roll"
input = "output"
signal = "doublet"
amplitude = 20
pulse_s = 1.0
use = "estimation"
"""


def test_predicted_peak_is_the_flown_one(tmp_path):
    mission = parse_mission(DOUBLET, tmp_path / "d.toml")
    (check,) = check_amplitudes(mission, defaults(), HexaSitl())
    camp = fly_headless(mission, tmp_path / "c", seed=1)
    with np.load(camp / "datasets" / "roll_doublet.npz") as z:
        flown = float(np.max(np.abs(z["u"])))
    assert check.peak_pct == pytest.approx(flown, rel=0.1), (check.peak_pct, flown)


def test_thesis_campaign_is_told_the_linear_amplitudes():
    checks = {c.manoeuvre: c for c in check_amplitudes(load_mission(MISSIONS / "thesis_sim.toml"),
                                                       defaults(), HexaSitl())}  # fmt: skip
    roll = checks["roll_chirp"]
    assert not roll.ok and roll.peak_pct > 100.0  # it saturates: 21 % of the record flown
    assert 0 < roll.linear_amplitude < 1.0  # deg: the angle reference's fast part is costly
    assert 'input = "output"' in roll.text() and "0.51°" in roll.text()
    assert not checks["yaw_chirp"].ok


def test_recommended_mission_stays_linear_and_check_says_so(tmp_path):
    mission = load_mission(MISSIONS / "linear_sim.toml")
    checks = check_amplitudes(mission, defaults(), HexaSitl())
    assert len(checks) == 6 and all(c.ok for c in checks), [c.text() for c in checks]
    assert all(c.limit_pct == LINEAR_SHARE * 100.0 for c in checks)
    cp = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "campaign", "check", "--json",
         str(MISSIONS / "thesis_sim.toml")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert cp.returncode == 0, cp.stderr
    doc = json.loads(cp.stdout)
    assert {c["manoeuvre"]: c["ok"] for c in doc["linearity"]}["roll_chirp"] is False


SLOW = """
[mission]
name = "slow"
rate_hz = 60
[[manoeuvre]]
name = "roll_chirp"
axis = "roll"
input = "output"
signal = "chirp"
amplitude = 16
f_start_hz = 0.1
f_stop_hz = 2.0
duration_s = 20
use = "estimation"
"""


def test_a_chirp_the_attitude_guard_would_stop_is_told_so_before_flight(tmp_path):
    # flown on hexa-sitl this stopped after 5 s: roll 12° from its command (SID_ANG_ERR)
    mission = parse_mission(SLOW, tmp_path / "s.toml")
    (check,) = check_amplitudes(mission, defaults(), HexaSitl())
    assert check.peak_pct <= check.limit_pct and not check.angle_ok and not check.ok
    assert check.angle_err_deg > 12.0 and "may stop it" in check.text()
    assert check.linear_amplitude == pytest.approx(16.0 * 7.2 / check.angle_err_deg, rel=0.01)
    camp = fly_headless(mission, tmp_path / "c", seed=1)
    manifest = json.loads((camp / "manifest.json").read_text())
    (event,) = manifest["events"]
    assert event.startswith("roll_chirp: the vehicle would have stopped it")
    # its dataset ends where the vehicle would have stopped it, as a flown campaign's does
    stop_s = float(event.split("stopped it after ")[1].split(" s")[0])
    (ds,) = manifest["datasets"]
    assert stop_s < 19.0 and ds["samples"] == pytest.approx((stop_s + 0.5) * 60, abs=90)


SATURATING = """
[mission]
name = "sat"
rate_hz = 60
[[manoeuvre]]
name = "yaw_chirp"
axis = "yaw"
input = "rate"
signal = "chirp"
amplitude = 15
f_start_hz = 0.5
f_stop_hz = 2.0
duration_s = 20
use = "estimation"
"""


def test_a_record_at_the_output_limit_gets_no_known_loop(tmp_path):
    from hexagcs.ident.datafiles import read_campaign

    mission = parse_mission(SATURATING, tmp_path / "s.toml")
    assert not check_amplitudes(mission, defaults(), HexaSitl())[0].ok  # told before flight
    camp = fly_headless(mission, tmp_path / "c", seed=1)
    with np.load(camp / "datasets" / "yaw_chirp.npz") as z:
        assert float(z["saturated"]) > 0.01
    ((est, _),) = read_campaign(camp)[0].values()
    # the indirect approach would take out a linear controller that did not fly
    assert est.r is not None and est.loop is None
