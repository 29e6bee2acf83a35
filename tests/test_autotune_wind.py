"""The whole loop in wind against a real hexa-sitl, and the disturbance's share of a record.

The smoke mission flown in the envelope's wind (5 m/s with 1 m/s of turbulence: hexa-sitl's
SIM_WIND_SPD and SIM_WIND_TURB, set by the mission for the campaign and the verification
alike) stays within its drift limit, reports the share of the rate's variance the
excitation does not explain, and tunes and verifies roll, or (in about one flight of five
or six) refuses it with nothing uploaded. That turbulence (correlated over 2 s) pushes the position, hardly the rates; gusts
of 0.05 s reach them, and the same mission flown headless in them has a larger share than
in calm air.
"""

import asyncio
import json
from pathlib import Path

from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import parse_mission
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.pipeline import DISTURBANCE_WARN, disturbance_of, identify
from hexagcs.localsitl import LocalSitl
from hexagcs.tune.autotune import autotune

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
WIND = {"SIM_WIND_SPD": 5.0, "SIM_WIND_TURB": 1.0}
WIND_CHIRP_S = 24.0
GUSTS = {"SIM_WIND_SPD": 5.0, "SIM_WIND_TURB": 5.0, "SIM_WIND_TC": 0.05}


def _mission(params: dict[str, float], chirp_s: float = 12.0):
    """The smoke mission with ``params``, its chirp ``chirp_s`` long."""
    lines = "".join(f"{k} = {v:g}\n" for k, v in params.items())
    text = SMOKE.read_text().replace("LAND_SPEED = 1.0\n", "LAND_SPEED = 1.0\n" + lines)
    text = text.replace("duration_s = 12\n", f"duration_s = {chirp_s:g}\n")
    return parse_mission(text, SMOKE)


def _headless_share(tmp_path: Path, name: str, params: dict[str, float]) -> float:
    """The roll record's disturbance share of the smoke mission flown headless in ``params``
    (the mission's seed: the same vehicle, sensor noise and excitation noise each time)."""
    d = fly_headless(_mission(params), tmp_path / name)
    (est, val) = read_campaign(d)[0]["roll"]
    return disturbance_of(identify(est, "arx", [2, 1, 1], validation=val))["share"]


def test_autotune_in_wind_tunes_and_verifies_or_refuses_with_nothing_uploaded(tmp_path):
    async def main():
        sitl = LocalSitl(speedup="max", state_dir=tmp_path / "vehicle", seed=3)
        sitl.start()
        address = await sitl.wait_ready()
        try:
            # a longer record than the smoke's 12 s: in wind a third of those flights gave
            # no feasible design; with 24 s about one in five or six still does (the best
            # model a frequency-domain fit with an unstable slow pair, the time-domain
            # models near 50 % of fit), a known weakness of the design's model choice on
            # windy records, which this test holds to a clean refusal
            mission = _mission(WIND, chirp_s=WIND_CHIRP_S)
            # the robust gate has its own tests; here the record and the design in wind
            return await autotune(mission, tmp_path / "out", address=address, robust_samples=0)
        finally:
            await asyncio.to_thread(sitl.stop)

    summary = asyncio.run(main())
    roll = summary["axes"]["roll"]
    if roll["params"]:
        assert roll["kp"] > 0
        # verified: the verification flight (in the same wind) measured the step and did
        # not put the previous gains back (autotune raises NotVerifiedError, exit 10)
        assert roll["verified"]["rise_s"] > 0 and roll["verified"]["overshoot_pct"] >= 0
    else:
        # refused: said why, nothing went up to the vehicle and nothing was flown with it
        assert "no identified model gave a feasible design" in roll["warnings"], roll
        assert not summary["upload"].get("params") and not roll["verified"]
        assert not (tmp_path / "out" / "verify").exists()
    dist = summary["ident"]["roll"]["disturbance"]
    assert dist["against"] == "excitation" and dist["band_hz"][1] > dist["band_hz"][0]
    assert 0.0 < dist["share"] < DISTURBANCE_WARN, dist
    # the wind blew while the campaign flew, and it stayed within its drift limit
    manifest = json.loads((tmp_path / "out" / "campaign" / "manifest.json").read_text())
    assert manifest["parameters"]["SIM_WIND_SPD"] == 5.0 and manifest["status"] == "complete"


def test_gusts_raise_the_disturbance_share_over_calm_air(tmp_path):
    calm = _headless_share(tmp_path, "calm", {})
    gusts = _headless_share(tmp_path, "gusts", GUSTS)
    assert 0.0 < calm < DISTURBANCE_WARN
    assert gusts > calm + 0.03, (calm, gusts)
