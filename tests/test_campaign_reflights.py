"""An identification campaign flies again the manoeuvres whose log records were dropped:
the decision on recorded masks, and a campaign against a real hexa-sitl whose log is
holed until the first chirp is flown."""

import asyncio
from pathlib import Path

import numpy as np
import pytest

from hexagcs.campaigns import reflights
from hexagcs.campaigns.mission import parse_mission
from hexagcs.campaigns.reflights import (
    RECORDED_MIN,
    REFLIGHTS,
    keep_best,
    recorded_share,
    to_fly_again,
)
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.ident.datafiles import read_campaign
from hexagcs.vehicle import connect

SMOKE = Path(__file__).parent.parent / "missions" / "smoke.toml"
#: The recorded share the hexa-sitl campaigns below ask for, above what their injected
#: holes leave (about 70 %).
STRICT = 0.9


def _holed(n: int, hole: int, period: int) -> np.ndarray:
    """A recorded mask of ``n`` samples with ``hole`` missing in every ``period``."""
    return (np.arange(n) % period >= hole).astype(float)


def test_share_and_decision_on_recorded_masks():
    whole = np.ones(400)
    tenth_short = _holed(400, 2, 20)  # 90 % kept: used as flown
    holed = _holed(400, 10, 20)  # 50 % kept
    assert recorded_share(whole) == 1.0 and recorded_share([]) == 0.0
    assert recorded_share(tenth_short) == pytest.approx(0.9)
    assert recorded_share(holed) == pytest.approx(0.5)
    shares = {
        "chirp": [recorded_share(holed)],
        "doublet": [recorded_share(whole)],
        "sweep": [recorded_share(tenth_short)],
    }
    assert to_fly_again(shares) == ["chirp"]
    # flown again and still holed, it flies until it has flown 1 + REFLIGHTS times
    shares["chirp"] += [recorded_share(holed)] * REFLIGHTS
    assert to_fly_again(shares) == []
    assert reflights.still_holed(shares) == ["chirp"]
    # one flight that kept it whole is enough
    assert to_fly_again({"chirp": [0.5, 0.95]}) == []
    assert to_fly_again({"chirp": [0.5]}, reflights=0) == []
    assert to_fly_again({"chirp": [0.95]}, min_share=0.99) == ["chirp"]


def test_recorded_arducopter_campaigns():
    # ArduCopter's SITL on a loaded machine: the yaw estimation record kept 82.5 % of its
    # samples on records, its validation 99.8 %; the roll campaign at speedup 10 kept 99.8 % of both.
    data = Path(__file__).parent / "data"
    shares = {}
    for axis in ("roll", "yaw"):
        for use in ("est", "val"):
            z = np.load(
                data / f"arducopter_sitl_{axis}_campaign" / "datasets" / f"{axis}_{use}.npz"
            )
            shares[f"{axis}_{use}"] = [recorded_share(z["recorded"])]
    assert shares["yaw_est"] == [pytest.approx(0.825)]
    # 82.5 % is what ArduCopter's SITL keeps at its best: used as flown; under 60 % not
    assert to_fly_again(shares) == []
    assert to_fly_again({**shares, "yaw_est": [0.47]}) == ["yaw_est"]


def test_best_recorded_flight_is_kept_and_recorded():
    kept = keep_best(
        [(1, "chirp", 0.62), (1, "doublet", 1.0), (2, "chirp", 1.0), (3, "chirp", 0.8)]
    )
    assert kept.kept_flight("chirp") == 2 and kept.kept_flight("doublet") == 1
    assert kept.record()["chirp"] == {
        "flights": [
            {"flight": 1, "recorded": 0.62},
            {"flight": 2, "recorded": 1.0},
            {"flight": 3, "recorded": 0.8},
        ],
        "kept": 2,
    }
    # equal shares: the earlier flight
    assert keep_best([(1, "chirp", 0.7), (2, "chirp", 0.7)]).kept_flight("chirp") == 1
    warning = reflights.holed_warning("chirp", [0.62, 0.7, 0.66])
    assert "62 %, 70 %, 66 %" in warning and "LOG_BITMASK" in warning
    assert "--speedup" in warning and "faster medium" in warning


def test_campaign_flies_a_holed_chirp_again_and_keeps_the_whole_one(start_sitl, tmp_path):
    # 150 ms of every 500 ms dropped from the log until the campaign's chirp has been
    # flown: its dataset keeps about 70 % of its samples on records, under the 90 % this
    # campaign asks for (Options.recorded_min; ArduCopter's SITL keeps 65-85 % in every
    # flight, which the default of 60 % uses as flown).
    # The holes end where the gap after it begins (SIM_LOG_HOLE_END set to the vehicle's
    # time then; a 5 s gap gives the setting time to arrive before the doublet), so the
    # chirp's second flight is logged whole.
    sitl = start_sitl(speedup="max")
    client = sitl.client()
    client.param_set("SIM_LOG_HOLE_MS", 150)
    client.param_set("SIM_LOG_HOLE_S", 0.5)
    client.close()
    mission = parse_mission(SMOKE.read_text().replace("gap_s = 0.5", "gap_s = 5"), SMOKE)
    out = tmp_path / "c"

    async def fly():
        vehicle = await connect(f"udpout:127.0.0.1:{sitl.port}", timeout=15.0)
        tasks = []

        def progress(p):
            if p.phase == "gap" and not tasks:
                end = vehicle.telemetry.vehicle_time_s()
                tasks.append(asyncio.ensure_future(vehicle.param.upload({"SIM_LOG_HOLE_END": end})))  # fmt: skip

        try:
            opts = Options(vehicle=vehicle, progress=progress, recorded_min=STRICT)
            res = await run_campaign(mission, out, opts)
            assert tasks and (await tasks[0]).ok
            return res
        finally:
            await vehicle.close()

    res = asyncio.run(fly())
    man = res.manifest
    assert res.status == "complete" and man["warnings"] == []
    assert [f["number"] for f in man["flights"]] == [1, 2]
    assert "roll_chirp" in [w["manoeuvre"] for w in man["flights"][1]["windows"]]
    chirp = man["records"]["roll_chirp"]
    first, second = (f["recorded"] for f in chirp["flights"])
    assert 0.4 < first < STRICT and second == 1.0 and chirp["kept"] == 2
    # the doublet after the holes ended: flown once, whole (again only if the setting
    # came late; whole in the flight kept either way)
    assert reflights.kept_share(man["records"]["roll_doublet"]) == 1.0
    assert any("roll_chirp" in e and "flown again" in e for e in man["events"])
    kept = next(d for d in man["datasets"] if d["manoeuvre"] == "roll_chirp")
    assert kept["flight"] == 2 and kept["recorded"] == 1.0
    assert kept["longest_unrecorded_s"] == 0.0
    # The files identification reads are the second flight's, whole.
    for name in ("roll_chirp", "roll_est"):
        z = np.load(out / "datasets" / f"{name}.npz")
        assert z["recorded"].min() == 1.0 and z["recorded"].size == kept["samples"]
    data, _ = read_campaign(out)
    est, val = data["roll"]
    assert est.y.size == kept["samples"] and val is not None
    # Resumed, the complete campaign flies nothing and keeps the same choice.
    again = asyncio.run(run_campaign(mission, out, Options(address=f"udpout:127.0.0.1:{sitl.port}", resume=True)))  # fmt: skip
    assert len(again.manifest["flights"]) == 2
    assert again.manifest["records"] == man["records"]


def test_a_chirp_holed_in_every_flight_is_a_warning_that_says_what_to_do(start_sitl, tmp_path):
    # Holes at every time: the chirp and the doublet keep about 70 % in each of their
    # 1 + reflights flights; the campaign completes, keeps the first flight of each and
    # warns for both.
    sitl = start_sitl(speedup="max")
    client = sitl.client()
    client.param_set("SIM_LOG_HOLE_MS", 150)
    client.param_set("SIM_LOG_HOLE_S", 0.5)
    client.close()
    mission = parse_mission(SMOKE.read_text(), SMOKE)
    opts = Options(address=f"udpout:127.0.0.1:{sitl.port}", reflights=1, recorded_min=STRICT)
    res = asyncio.run(run_campaign(mission, tmp_path / "c", opts))
    man = res.manifest
    assert res.status == "complete" and len(man["flights"]) == 2
    for name in ("roll_chirp", "roll_doublet"):
        shares = [f["recorded"] for f in man["records"][name]["flights"]]
        assert len(shares) == 2 and RECORDED_MIN < max(shares) < STRICT
        kept = man["records"][name]["kept"]
        assert shares[kept - 1] == max(shares)
    warned = [w for w in man["warnings"] if "LOG_BITMASK" in w]
    assert [w.split(":")[0] for w in warned] == ["roll_chirp", "roll_doublet"]
