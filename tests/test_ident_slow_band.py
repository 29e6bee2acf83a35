"""The frequency-domain fits' order is judged over windows long enough for the slow poles a
verification step depends on: on thesis_sim's roll (headless, seed 4) the order chosen over
2 s windows, fd(2,0), is 25 dB off the truth below 0.3 Hz; over 8 s windows fd(4,2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexagcs.campaigns.headless import fly_headless
from hexagcs.campaigns.mission import load_mission
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.pipeline import identify
from hexagcs.ident.structures import TF_WINDOW_S
from hexagcs.ident.truth import compare_to_truth

THESIS = Path(__file__).resolve().parent.parent / "missions" / "thesis_sim.toml"


def test_the_fd_order_is_chosen_on_the_slow_band_a_step_depends_on(tmp_path):
    camp = fly_headless(load_mission(THESIS), tmp_path / "c", seed=4)
    sets, truths = read_campaign(camp)
    est, val = sets["roll"]
    r = identify(est, validation=val)  # as autotune identifies it
    (chosen,) = [m for m in r.models if m.structure == "fd"]
    assert TF_WINDOW_S >= 8.0
    assert chosen.name == "fd(4,2)", chosen.name
    slow = compare_to_truth(chosen, truths["roll"], (0.05, 0.3), hold_ts=r.est.hold_ts)
    assert float(np.max(np.abs(slow.mag_err_db))) < 12.0
