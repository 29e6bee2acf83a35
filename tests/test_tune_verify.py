"""Scoring a flown rate doublet against its reference and the designed closed loop."""

import numpy as np
import pytest
from scipy import signal as sps

from hexagcs.tune.autotune import doublet_from_dataset, verification_mission

GC = {"num": [144.0], "den": [1.0, 16.8, 144.0]}  # ωn 12 rad/s, ζ 0.7


def _doublet_file(tmp_path, y_of_ref):
    fs = 60.0
    t = np.arange(int(2.0 * fs)) / fs
    amp = np.radians(20.0)
    ref = np.where(t < 0.5, amp, np.where(t < 1.0, -amp, 0.0))
    path = tmp_path / "d.npz"
    np.savez(path, t=t, ref=ref, y=y_of_ref(t, ref))
    return path


def test_a_flight_that_follows_the_design_scores_near_100(tmp_path):
    def as_designed(t, ref):
        sysd = sps.cont2discrete((GC["num"], GC["den"]), t[1] - t[0], method="zoh")
        return sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), ref)

    m = doublet_from_dataset(_doublet_file(tmp_path, as_designed), GC)
    assert m["design_fit_pct"] == pytest.approx(100.0, abs=1e-6)
    # ζ 0.7: the reversal, a step of twice the amplitude, overshoots by 4.6 % of it.
    assert m["peak_ratio"] == pytest.approx(1.09, abs=0.02)


def test_a_slower_flight_than_designed_scores_lower(tmp_path):
    def sluggish(t, ref):
        return sps.lfilter([0.05], [1.0, -0.95], ref)  # τ ≈ 0.33 s, far slower than the design

    m = doublet_from_dataset(_doublet_file(tmp_path, sluggish), GC)
    assert m["design_fit_pct"] < 70.0
    assert "design_fit_pct" not in doublet_from_dataset(_doublet_file(tmp_path, sluggish))


def test_verification_flies_a_step_and_a_doublet_per_axis():
    mission = verification_mission(["roll", "yaw"])
    names = [(m.name, m.signal, m.input) for m in mission.manoeuvres]
    assert names == [
        ("roll_step_up", "step", "rate"),
        ("roll_doublet", "doublet", "rate"),
        ("yaw_step_up", "step", "rate"),
        ("yaw_doublet", "doublet", "rate"),
    ]
