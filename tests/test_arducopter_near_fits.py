"""Among models that fit an ArduCopter campaign alike, one of fewer poles than the vehicle's
rate plant has does not win by promising a faster loop.

``tests/data/arducopter_sitl_yaw_campaign`` holds the yaw chirps (estimation and validation,
100 Hz) of a ``benchmarks/arducopter_autotune.py`` campaign on ArduCopter's SITL at speedup 10
on a loaded machine, and the vehicle's yaw parameters. There its first-order models
(ARX(1,1,1), ARMAX(1,1,1,1), OE(1,1,1)) fitted the validation record within 1.6 points of
the P2 (99.2 %), and the design on OE(1,1,1), faster than the P2's, was predicted at 22.1 %
and flew 30.8 %.
"""

from __future__ import annotations

from pathlib import Path

from hexagcs.ident.datafiles import read_campaign
from hexagcs.tune.pipeline import (
    campaign_loop,
    campaign_profile,
    near_fit_pct,
    plant_poles,
    tune_dataset_axis,
)

CAMPAIGN = Path(__file__).parent / "data" / "arducopter_sitl_yaw_campaign"


def test_a_first_order_model_does_not_take_the_yaw_design_from_the_p2():
    profile, params = campaign_profile(CAMPAIGN)
    sets, _ = read_campaign(CAMPAIGN, ("yaw",))
    est, val = sets["yaw"]
    tu, used, _ = tune_dataset_axis(
        "yaw", est, val, None, profile, params, loop=campaign_loop(profile, params, sets)
    )
    models = tu.source.models
    best = max(m.fit_sim for m in models if m.fit_sim is not None)
    near = [m for m in models if m.fit_sim is not None and m.fit_sim >= best - near_fit_pct(best)]
    # first-order models fit within the near fit: they would compete
    assert any(plant_poles(m.continuous) == 1 for m in near if m.continuous is not None)
    assert tu.params and plant_poles(used.continuous) >= profile.loop_model().min_plant_poles
    assert used.name == "process(P2)", (used.name, [(m.name, m.fit_sim) for m in near])
