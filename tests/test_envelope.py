"""The plant across the envelope: operating points flown in one campaign on a real
hexa-sitl against each point's truth, the thrust-curve and schedule fits, the schedule
onboard."""

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from hexagcs import cli, paramfile
from hexagcs.autopilots.arducopter.envelope import arducopter_advice
from hexagcs.autopilots.px4.envelope import px4_advice
from hexagcs.campaigns.mission import MissionError, load_mission, parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.errors import HexaError
from hexagcs.ident.envelope import loop_crossover
from hexagcs.ident.envelope_cli import build
from hexagcs.tune.envelope_advice import EnvelopePoint
from hexagcs.tune.thrust_curve import curve_slope, fit_gain_schedule, fit_thrust_curve
from sitl.flight.schedule import schedule_factor
from sitl.headless import Scenario, run_scenario

MISSIONS = Path(__file__).parent.parent / "missions"
ENVELOPE = MISSIONS / "envelope_sim.toml"
#: How close each identified gain's change from the mission's point comes to the truth's:
#: the ratio (1 + change identified)/(1 + change true). K/T_p (the gain above the motors'
#: pole, where the loop crosses over and the schedule is fitted) within ±10 %: 0.95-1.08
#: over seeds 1-3 and four repeated runs of seed 3. K within ±30 %: at 25 % throttle the
#: default gains fly with 8° of phase margin, the record is the loop's resonance at 4.5 Hz
#: and K, the response's low-frequency end, came 0.77-1.10 of the truth's change over the
#: same runs (0.95-1.05 at the other points).
HF_GAIN_TOL = 0.10
GAIN_TOL = 0.30
#: At that resonant quarter throttle K/T_p scatters more from flight to flight: 0.895-1.087
#: of the truth's change over eleven runs (four of them beside the whole suite or each
#: other), against 0.976-1.006 at the other points in the same four.
RESONANT = {"thr25": 0.20}


def test_gain_schedule_fit_recovers_the_curve_and_matches_the_vehicle():
    a = np.array([0.25, 0.4, 0.5, 0.62, 0.75, 0.5])
    v = np.array([12.6, 12.6, 12.6, 12.6, 12.6, 10.5])
    c1, c2, n = -2.4, 5.0, 1.1
    g = 0.35 * (v / 12.6) ** n * (1 + c1 * (a - 0.5) + c2 * (a - 0.5) ** 2)
    fit = fit_gain_schedule(a, v, g, thr_ref=0.5, v_ref=12.6)
    assert fit.c1 == pytest.approx(c1, abs=1e-3) and fit.c2 == pytest.approx(c2, abs=1e-3)
    assert fit.vexp == pytest.approx(n, abs=1e-3) and fit.rms_rel < 1e-6
    # the vehicle's compiled schedule multiplies its gains by the same factor
    for ai, vi in zip(a, v, strict=True):
        onboard = schedule_factor(ai, vi / 12.6, 0.5, fit.c1, fit.c2, fit.vexp, 2.5)
        assert onboard == pytest.approx(float(fit.factor(ai, vi)), rel=1e-6)
    assert schedule_factor(0.5, 1.0, 0.5, c1, c2, n, 2.5) == 1.0
    assert schedule_factor(0.05, 1.0, 0.5, -2.4, 0.0, 1.0, 2.5) == pytest.approx(1 / 2.08, rel=1e-3)
    with pytest.raises(HexaError, match="at least 3"):
        fit_gain_schedule(a[:2], v[:2], g[:2], 0.5, 12.6)
    with pytest.raises(HexaError, match="positive"):
        fit_gain_schedule(a, v, np.where(a > 0.6, np.nan, g), 0.5, 12.6)


def test_thrust_curve_fit_gives_arducopter_and_px4_their_parameters():
    a = np.array([0.25, 0.4, 0.55, 0.7, 0.55])
    v = np.array([12.6, 12.6, 12.6, 12.6, 10.5])
    g = 3.0 * curve_slope(a, v / 12.6, 0.65, 0.15)  # a propulsion as ArduCopter models it
    fit = fit_thrust_curve(a, v, g)
    assert fit.expo == pytest.approx(0.65, abs=1e-3)
    assert fit.spin_min == pytest.approx(0.15, abs=1e-3)
    pts = [
        EnvelopePoint(f"p{i}", ai, vi, gi)
        for i, (ai, vi, gi) in enumerate(zip(a, v, g, strict=True))
    ]
    ac = arducopter_advice(pts)["params"]
    assert ac["MOT_THST_EXPO"] == pytest.approx(0.65, abs=2e-3)
    assert ac["MOT_SPIN_MIN"] == pytest.approx(0.15, abs=2e-3)
    assert (ac["MOT_BAT_VOLT_MAX"], ac["MOT_BAT_VOLT_MIN"]) == (12.6, 10.5)
    # a flattening curve: PX4 cannot take a negative factor and says so
    flat = [EnvelopePoint(p.name, p.throttle, 12.6, 1.0 - 0.8 * p.throttle) for p in pts[:4]]
    adv = px4_advice(flat)
    assert adv["params"]["THR_MDL_FAC"] == 0.0 and "below 0" in " ".join(adv["notes"])


def test_mission_points_are_checked(tmp_path):
    text = ENVELOPE.read_text()
    mission = parse_mission(text, ENVELOPE)
    assert mission.points["thr75"] == {"SIM_MASS": 2.40}
    assert [m.point for m in mission.manoeuvres][::4] == ["", "thr25", "thr75", "empty"]
    bad = text.replace('point = "thr75"', 'point = "heavy"', 1)
    with pytest.raises(MissionError, match="no operating point 'heavy'"):
        parse_mission(bad, tmp_path / "m.toml")
    with pytest.raises(MissionError, match="points.thr25.FS_GCS_ENABLE"):
        parse_mission(text.replace("{ SIM_MASS = 1.33 }", "{ FS_GCS_ENABLE = 0 }"), ENVELOPE)


def test_envelope_on_hexa_sitl_follows_the_truth_at_each_point(tmp_path):
    out = tmp_path / "c"
    mission = load_mission(ENVELOPE)
    res = asyncio.run(run_campaign(mission, out, Options(speedup=20)))
    assert res.status == "complete"
    man = json.loads((out / "manifest.json").read_text())
    assert set(man["points"]) == {"thr25", "thr75", "empty"}
    assert man["restore"] == {} and man["restored"]["SIM_MASS"] == 2.02  # set back after
    doc = build(str(out), ("roll", "pitch"), (0.4, 3.0), None)
    pts = doc["points"]
    # the flown throttle and battery of each point, from the vehicle's log
    assert pts["thr25"]["throttle"] == pytest.approx(0.25, abs=0.03)
    assert pts["mission"]["throttle"] == pytest.approx(0.50, abs=0.03)
    assert pts["thr75"]["throttle"] == pytest.approx(0.75, abs=0.03)
    assert pts["empty"]["battery_v"] == 10.5 and pts["empty"]["throttle"] > 0.75
    for axis in ("roll", "pitch"):
        for fig, tol in (("hf_gain", HF_GAIN_TOL), ("gain", GAIN_TOL)):
            change = doc["changes"][axis][fig]
            for name in ("thr25", "thr75", "empty"):
                got, want = change[name]["identified"], change[name]["truth"]
                bound = max(tol, RESONANT.get(name, 0.0))
                assert (1 + got) / (1 + want) == pytest.approx(1.0, abs=bound), (axis, fig, name)
        # the truth: above the motors' pole a quarter throttle has 1.6 times the gain of
        # half, three quarters 0.7 of it, the empty battery 0.54
        hf = doc["changes"][axis]["hf_gain"]
        assert hf["thr25"]["truth"] > 0.5 and -0.4 < hf["thr75"]["truth"] < -0.2
        row = pts["thr25"]["axes"][axis]
        assert 0.2 < row["identified"]["bandwidth_hz"] < 2.0
        assert 0 < row["identified"]["delay_s"] < 0.05 and row["fit"]["coherence"] > 0.9
    adv = doc["advice"]["params"]
    assert adv["ATC_GS_ENABLE"] == 1 and adv["ATC_GS_C1"] < 0  # the gain falls with throttle
    # the command line: the same advice, and a .param file for params upload
    param = tmp_path / "schedule.param"
    assert cli.main(["envelope", str(out), "--out", str(param)]) == 0
    assert paramfile.load(param) == pytest.approx(adv)
    assert cli.main(["envelope", str(out), "--band", "3:1"]) == 2


def _flown_crossover(params: dict) -> float:
    """hexa-sitl's flight software flown headless with a roll chirp at the output; the
    crossover the flight measures (Hz)."""
    lead, dur, f0, f1 = 2.0, 40.0, 0.5, 8.0
    k = np.log(f1 / f0) / dur

    def excitation(tt):
        t = tt - lead
        x = 8.0 * np.sin(2 * np.pi * f0 * (np.exp(k * t) - 1.0) / k)
        return np.where((t >= 0) & (t < dur), x, 0.0), np.full(tt.size, 10)  # roll output

    res = run_scenario(Scenario(duration=lead + dur, start_altitude=5.0, excitation=excitation,
                                params=params, seed=1, poshold=1.0))  # fmt: skip
    on = (res.t >= lead) & (res.t < lead + dur)
    fc, _ = loop_crossover(res["excitation"][on], res["up"][on], res.control_hz, (f0, f1))
    assert fc is not None
    return fc


def test_onboard_schedule_holds_the_flown_crossover():
    # the schedule hexagcs envelope fitted in one run of missions/envelope_sim.toml
    schedule = {"ATC_GS_ENABLE": 1, "ATC_GS_THR_REF": 0.5035, "ATC_GS_V_REF": 12.6,
                "ATC_GS_C1": -1.78, "ATC_GS_C2": 2.15}  # fmt: skip
    half = {"SIM_MASS": 2.02}  # 50 % throttle
    empty = {**half, "SIM_BATT_V": 10.5}  # 80 % throttle, 0.54 of the gain
    fc_half = _flown_crossover(half)
    assert _flown_crossover({**half, **schedule}) == pytest.approx(fc_half, rel=0.01)
    fc_empty = _flown_crossover(empty)
    assert fc_empty < 0.8 * fc_half
    assert _flown_crossover({**empty, **schedule}) == pytest.approx(fc_half, rel=0.03)


def test_a_headless_flight_refuses_operating_points(tmp_path):
    from hexagcs.campaigns.headless import fly_headless

    with pytest.raises(MissionError, match="operating points"):
        fly_headless(load_mission(ENVELOPE), tmp_path / "c")
