"""The whole loop on the smoke mission against a real hexa-sitl: the tuned gains land on
the vehicle and the verification flight measures the step they give."""

import asyncio
import json
import sys
from pathlib import Path

import pytest
from conftest import run_own_time

from hexagcs import paramfile
from hexagcs.campaigns.mission import load_mission
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.autotune import autotune
from hexagcs.vehicle import connect

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"


async def _with_sitl(tmp_path, body):
    """``await body(address)`` against a fresh local hexa-sitl, stopped afterwards."""
    sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=3)
    sitl.start()
    address = await sitl.wait_ready()
    try:
        return await body(address)
    finally:
        await asyncio.to_thread(sitl.stop)


async def _params(address, names=None):
    v = await connect(address, timeout=15.0)
    try:
        if names is None:
            return await v.param.fetch_all()
        return {n: await v.param.get(n) for n in names}
    finally:
        await v.close()


def test_autotune_smoke_end_to_end(tmp_path):
    async def main(address):
        summary = await autotune(load_mission(SMOKE), tmp_path / "out", address=address)
        return summary, await _params(address)

    summary, onboard = asyncio.run(_with_sitl(tmp_path, main))
    roll = summary["axes"]["roll"]
    assert roll["kp"] > 0 and roll["params"]
    gains = paramfile.load(tmp_path / "out" / "gains.param")
    for name, value in gains.items():
        assert onboard[name] == pytest.approx(value, rel=1e-5, abs=1e-6), name
    assert roll["designed"]["overshoot_pct"] >= 0
    assert roll["verified"]["rise_s"] > 0 and roll["verified"]["overshoot_pct"] >= 0
    # The flight bears the design out: overshoot within the designed one plus 10 points.
    assert roll["verified"]["overshoot_pct"] <= roll["designed"]["overshoot_pct"] + 10.0, roll
    summary_file = json.loads(
        (tmp_path / "out" / "autotune.json").read_text(), parse_constant=pytest.fail
    )
    assert summary_file["axes"]["roll"]["kp"] == pytest.approx(roll["kp"])
    # The doublet flown with the new gains is the one the designed closed loop predicts.
    assert roll["verified"]["doublet_design_fit_pct"] > 50.0, roll["verified"]
    assert roll["margins"]["flown_pm_deg"] > 30.0
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| roll |" in report and "verified" in report


def test_autotune_cli_refuses_existing_result(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "autotune.json").write_text(json.dumps({}))
    cp = run_own_time(
        [sys.executable, "-m", "hexagcs.cli", "autotune", str(SMOKE), "--out", str(out)], 60
    )
    assert cp.returncode == 2 and "already holds" in cp.stderr


def test_gains_upload_remembers_and_restores_the_previous_values(tmp_path):
    from hexagcs.tune.autotune import _restore, _upload

    new = {"ATC_RAT_RLL_P": 31.0, "ATC_RAT_RLL_D": 4.5}

    async def main(address):
        report, before = await _upload(address, new)
        flown = await _params(address, new)
        restored = await _restore(address, before)
        return report, before, flown, restored, await _params(address, new)

    report, before, flown, restored, after = asyncio.run(_with_sitl(tmp_path, main))
    assert report["ok"] and before == {"ATC_RAT_RLL_P": 10.0, "ATC_RAT_RLL_D": 20.0}
    assert flown == pytest.approx({"ATC_RAT_RLL_P": 31.0, "ATC_RAT_RLL_D": 4.5})
    assert restored and after == before
