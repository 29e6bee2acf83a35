"""The outer loop in the whole autotune on a real hexa-sitl: the angle P designed on the
closed rate loop just designed, uploaded with the rate gains and read back, and an angle
step flown in STABILIZE and judged against the design's prediction."""

import asyncio
import json
from pathlib import Path

import pytest

from hexagcs import paramfile
from hexagcs.campaigns.mission import load_mission
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.angle_stage import OVERSHOOT_AGREE_PCT, OVERSHOOT_GOAL_PCT, RISE_AGREE_SHARE
from hexagcs.tune.autotune import autotune
from hexagcs.vehicle import connect

#: The roll half of missions/thesis_sim.toml (Table 5.1's reference-injected chirp and
#: doublet): the rate model the angle loop is designed around must be the vehicle's, and
#: the smoke mission's 12 s output chirp leaves some of its designs 5 points off in the
#: rate step itself.
MISSION = """
[mission]
name = "roll_angle"
path = "onboard"
rate_hz = 50
angle_limit_deg = 25
abort_angle_deg = 45
altitude_m = 10
settle_s = 5
gap_s = 5
seed = 1

[[manoeuvre]]
name = "roll_chirp"
axis = "roll"
input = "angle"
signal = "chirp"
amplitude = 15
f_start_hz = 0.1
f_stop_hz = 5.0
duration_s = 300
noise = 0.1
filter_hz = 5.0
use = "estimation"

[[manoeuvre]]
name = "roll_doublet"
axis = "roll"
input = "angle"
signal = "doublet"
amplitude = 15
pulse_s = 1.0
filter_hz = 5.0
use = "validation"
"""


def _modes(log: Path) -> list[tuple[int, int]]:
    """(TimeUS, mode number) of each MODE record of a DataFlash log."""
    from pymavlink import DFReader

    reader = DFReader.DFReader_binary(str(log))
    out = []
    while (m := reader.recv_match(type="MODE")) is not None:
        out.append((int(m.TimeUS), int(m.ModeNum)))
    return out


def test_autotune_designs_uploads_and_flies_the_angle_p(tmp_path):
    src = tmp_path / "roll_angle.toml"
    src.write_text(MISSION)

    async def main():
        sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=1)
        sitl.start()
        address = await sitl.wait_ready()
        try:
            # the robust gate is another test's: here the angle stage after the rate one
            summary = await autotune(
                load_mission(src), tmp_path / "out", address=address, robust_samples=0
            )
            v = await connect(address, timeout=15.0)
            try:
                onboard = {n: await v.param.get(n) for n in ("ATC_ANG_RLL_P", "ATC_RAT_RLL_P")}
            finally:
                await v.close()
            return summary, onboard
        finally:
            await asyncio.to_thread(sitl.stop)

    summary, onboard = asyncio.run(main())
    angle = summary["angle"]["roll"]
    assert set(summary["angle"]) == {"roll"}  # the mission tunes roll alone
    # designed by the rule on the closed rate loop: within the range, margins kept
    assert angle["param"] == "ATC_ANG_RLL_P" and angle["previous"] == 4.0
    assert 0.5 <= angle["p"] <= 50.0 and angle["bound"] in ("overshoot", "margins", "max")
    assert angle["designed"]["overshoot_pct"] <= 4.0 + 1e-6
    assert angle["pm_deg"] >= 30.0 and angle["gm_db"] >= 6.0 - 0.05
    # uploaded with the rate gains, read back from the vehicle
    gains = paramfile.load(tmp_path / "out" / "gains.param")
    assert gains["ATC_ANG_RLL_P"] == pytest.approx(angle["p"], rel=1e-6)
    assert onboard["ATC_ANG_RLL_P"] == pytest.approx(angle["p"], rel=1e-5)
    assert onboard["ATC_RAT_RLL_P"] == pytest.approx(gains["ATC_RAT_RLL_P"], rel=1e-5)
    # flown in STABILIZE and measured against its prediction, the verdict saying which:
    # as designed within the stated margins, else how it differs and what to do. (How
    # closely the flight follows the prediction is not held here: on some flights the
    # step overshoots several points more than the model says, which benchmarks/envelope.py
    # measures and docs/tuning.md explains.)
    flown, predicted = angle["verified"], angle["predicted"]
    assert flown["rise_s"] > 0 and flown["overshoot_pct"] >= 0, angle
    agrees = abs(flown["overshoot_pct"] - predicted["overshoot_pct"]) <= OVERSHOOT_AGREE_PCT and (
        abs(flown["rise_s"] - predicted["rise_s"]) <= RISE_AGREE_SHARE * predicted["rise_s"]
    )
    assert (flown["verdict"] == "flew as designed") == agrees, angle
    if flown["overshoot_pct"] > OVERSHOOT_GOAL_PCT:
        assert angle["warnings"], angle  # over the goal: a warning says what to do
    out = tmp_path / "out"
    manifest = json.loads((out / "verify-angle" / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert [d["manoeuvre"] for d in manifest["datasets"]] == ["roll_angle_step"]
    # the step's window lies in STABILIZE (mode 0) in the vehicle's own log
    (window,) = manifest["datasets"]
    modes = _modes(out / "verify-angle" / "flight1.bin")
    during = [m for t, m in modes if t <= window["start_us"]][-1]
    assert during == 0 and not [m for t, m in modes if window["start_us"] < t < window["end_us"]]
    # the rate steps are verified beside it, and both are in the report and the JSON
    assert summary["axes"]["roll"]["verified"]["rise_s"] > 0
    saved = json.loads((out / "autotune.json").read_text(), parse_constant=lambda _: None)
    assert saved["angle"]["roll"]["p"] == angle["p"]
    assert "| roll | ATC_ANG_RLL_P |" in (out / "report.md").read_text()
