"""The whole loop in wind against a real hexa-sitl: the smoke mission flown in a steady
5 m/s wind with gusts (hexa-sitl's SIM_WIND_SPD, SIM_WIND_TURB, SIM_WIND_TC, set by the
mission for the campaign and the verification alike) tunes, verifies, and reports a larger
share of the rate's variance that the excitation does not explain than the same mission in
calm air."""

import asyncio
import json
from pathlib import Path

from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import parse_mission
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.pipeline import disturbance_of, identify
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.autotune import autotune

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
# hexa-sitl's turbulence pushes mostly on the position; gusts this short reach the rates.
WIND = {"SIM_WIND_SPD": 5.0, "SIM_WIND_TURB": 5.0, "SIM_WIND_TC": 0.05}


def _mission(params: dict[str, float]):
    lines = "".join(f"{k} = {v:g}\n" for k, v in params.items())
    text = SMOKE.read_text().replace("LAND_SPEED = 1.0\n", "LAND_SPEED = 1.0\n" + lines)
    return parse_mission(text, SMOKE)


def _calm_share(tmp_path: Path) -> float:
    """The roll record's disturbance share of the smoke mission in calm air, flown headless
    with the same seed (the same vehicle, its sensor noise and excitation noise)."""
    d = fly_headless(_mission({}), tmp_path / "calm")
    (est, val) = read_campaign(d)[0]["roll"]
    return disturbance_of(identify(est, "arx", [2, 1, 1], validation=val))["share"]


def test_autotune_in_gusty_wind_tunes_verifies_and_reports_the_disturbance(tmp_path):
    async def main():
        sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=3)
        sitl.start()
        address = await sitl.wait_ready()
        try:
            return await autotune(_mission(WIND), tmp_path / "out", address=address)
        finally:
            await asyncio.to_thread(sitl.stop)

    summary = asyncio.run(main())
    roll = summary["axes"]["roll"]
    assert roll["params"] and roll["kp"] > 0
    # verified: the verification flight (in the same wind) measured the step and did not
    # put the previous gains back (autotune raises NotVerifiedError, exit 10, when it does)
    assert roll["verified"]["rise_s"] > 0 and roll["verified"]["overshoot_pct"] >= 0
    dist = summary["ident"]["roll"]["disturbance"]
    assert dist["against"] == "excitation" and dist["band_hz"][1] > dist["band_hz"][0]
    assert dist["share"] > _calm_share(tmp_path), dist
    assert dist["share"] < 1.0
    # the wind blew while the campaign flew, and it stayed within its drift limit
    manifest = json.loads((tmp_path / "out" / "campaign" / "manifest.json").read_text())
    assert manifest["parameters"]["SIM_WIND_SPD"] == 5.0 and manifest["status"] == "complete"


def test_the_calm_baseline_is_below_the_warning(tmp_path):
    from hexagcs.ident.pipeline import DISTURBANCE_WARN

    assert 0.0 < _calm_share(tmp_path) < DISTURBANCE_WARN
