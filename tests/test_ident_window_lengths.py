"""The frequency-domain fits' order on roll and pitch holds up over short and long
validation windows alike.

``tests/data/linear_sim_sitl_roll_campaign`` holds the roll chirp and doublet of a
``benchmarks/design_vs_flight.py`` campaign of ``missions/linear_sim.toml`` on hexa-sitl
(seed 5), the vehicle's parameters and its truth. Judged over 8 s windows alone its
fd(3,1) was within the tolerance of the best fit and, with the fewest parameters, chosen:
its design was predicted at 29 % and flew 17 %. Held to the 2 s windows as well, the
fd(4,2) is chosen, which describes the plant over the design band.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexagcs.ident import structures
from hexagcs.ident.datafiles import read_campaign
from hexagcs.ident.pipeline import identify
from hexagcs.ident.truth import compare_to_truth

CAMPAIGN = Path(__file__).parent / "data" / "linear_sim_sitl_roll_campaign"


def _chosen_fd(est, val):
    r = identify(est, "fd", validation=val)  # its fits as autotune makes them
    (chosen,) = [m for m in r.models if m.structure == "fd"]
    return chosen, r


def test_the_fd_order_holds_up_over_short_and_long_windows_alike(monkeypatch):
    sets, truths = read_campaign(CAMPAIGN, ("roll",))
    est, val = sets["roll"]
    chosen, r = _chosen_fd(est, val)
    assert chosen.name == "fd(4,2)", chosen.name
    band = compare_to_truth(chosen, truths["roll"], (0.3, 4.0), hold_ts=r.est.hold_ts)
    assert float(np.max(np.abs(band.mag_err_db))) < 1.0
    # Judged over the long windows alone (both lengths 8 s), the fewer parameters win.
    monkeypatch.setattr(structures, "TF_WINDOW_OTHER_S", structures.TF_WINDOW_S)
    alone, _ = _chosen_fd(est, val)
    assert alone.name == "fd(3,1)", alone.name
