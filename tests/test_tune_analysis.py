"""Margins, step metrics and figures of a design."""

import math

import control
import numpy as np
import pytest

from hexagcs.tune.analysis import (
    designed_step_metrics,
    intended_step_metrics,
    step_metrics,
)
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.margins import design_margins
from hexagcs.tune.plant import Plant, pade_order
from hexagcs.tune.plots import plot_all

THESIS = Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024))


def test_thesis_margins():
    m = design_margins(design(THESIS, -2 + 4j, 3))
    assert m.gm_db == math.inf  # "the amplitude margin was infinite"
    assert m.pm_deg == pytest.approx(55, abs=1)  # "phase margin ... 55 degrees"
    m = design_margins(design(THESIS, -2 + 2j, 3))
    assert m.pm_deg == pytest.approx(74.5, abs=1)  # "74 degrees"


def test_margins_with_exact_delay_match_high_order_pade():
    d = design(THESIS.with_delay(0.05), -2 + 4j, 3)
    m = design_margins(d)
    loop = control.tf(np.polymul([d.kd, d.kp, d.ki], d.plant.N), np.polymul([1, 0], d.plant.D))
    gm, pm, *_ = control.stability_margins(loop * control.tf(*control.pade(0.05, 10)))
    assert m.pm_deg == pytest.approx(pm, abs=0.05)
    assert m.gm_db == pytest.approx(20 * math.log10(gm), abs=0.05)
    assert m.pm_deg < design_margins(design(THESIS, -2 + 4j, 3)).pm_deg - 10


@pytest.mark.parametrize("delay, lam", [(0.0, -2 + 4j), (0.05, -2 + 4j), (0.2, -1 + 1j)])
def test_the_margins_read_as_python_control_reads_them(delay, lam):
    # The fast reading against python-control's own, on loops with a gain margin or none,
    # one and several phase crossings; and a lightly damped loop crossing |L| = 1 thrice.
    from hexagcs.tune.margins import (
        frequency_grid,
        loop_response,
        margins_from_response,
        margins_from_response_reference,
    )

    d = design(THESIS.with_delay(delay), lam, 3)
    resonant = (20.0 + 0j) / (np.poly1d([1.0, 0.4, 4.0])(1j * frequency_grid(d)))
    for resp, omega in ((loop_response(d, frequency_grid(d)), frequency_grid(d)),
                        (resonant, frequency_grid(d))):  # fmt: skip
        fast, ref = margins_from_response(resp, omega), margins_from_response_reference(resp, omega)
        for name in ("gm_db", "pm_deg", "w_phase_cross", "w_gain_cross"):
            a, b = getattr(fast, name), getattr(ref, name)
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9, nan_ok=True), name


def test_intended_step_is_appendix_c():
    # §6.2.1: λ = −2 ± 4j "rise time 0.345 seconds and an overshoot at 20.8%"
    s = intended_step_metrics(-2 + 4j)
    assert s.rise_s == pytest.approx(0.345, abs=0.005)
    assert s.overshoot_pct == pytest.approx(20.8, abs=0.1)
    # §6.2.2: λ = −2 ± 2j "rise time of 0.76 seconds and an overshoot at 4.3%"
    s = intended_step_metrics(-2 + 2j)
    assert s.rise_s == pytest.approx(0.76, abs=0.005)
    assert s.overshoot_pct == pytest.approx(4.3, abs=0.1)
    assert s.overshoot_pct == pytest.approx(100 * math.exp(-math.pi), abs=0.05)


def test_designed_step_has_zero_overshoot_above_intended():
    # The zeros near λ make the designed loop overshoot more than λ alone promises.
    d = design(THESIS, -2 + 4j, 3)
    s = designed_step_metrics(d)
    assert 25 < s.overshoot_pct < 32 and 0.15 < s.rise_s < 0.25
    assert math.isfinite(s.settling_s)


def test_step_metrics_of_known_curve_and_unsettled():
    t = np.linspace(0, 10, 10001)
    y = 1 - np.exp(-t)  # rise 10–90 %: ln 9 ≈ 2.197 s, settling 2 %: ln 50 ≈ 3.912 s
    m = step_metrics(t, y, 1.0)
    assert m.rise_s == pytest.approx(math.log(9), abs=2e-3)
    assert m.settling_s == pytest.approx(math.log(50), abs=2e-3)
    assert m.overshoot_pct == pytest.approx(0, abs=1e-9)
    assert step_metrics(t, 0.5 * y, 1.0).settling_s == math.inf


def test_pade_order_grows_with_delay():
    assert pade_order(0.0, 30) == 0
    orders = [pade_order(td, 30.0) for td in (0.01, 0.05, 0.2)]
    assert orders == sorted(orders) and orders[0] >= 1 and orders[-1] > orders[0]


def test_plots_written(tmp_path):
    d = design(THESIS.with_delay(0.02), -2 + 4j, 3)
    paths = plot_all(d, None, None, tmp_path, "x")
    assert [p.name for p in paths] == [
        "x_rlocus.png",
        "x_pzmap.png",
        "x_step.png",
        "x_bode.png",
        "x_nyquist.png",
    ]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_a_delay_of_no_phase_over_the_band_gets_no_approximant():
    # a fitted delay at its lower bound: its first-order approximant's pole at −2/Td
    # (−2e24) made the closed loop's coefficients overflow and its step NaN
    assert pade_order(1.7e-24, 400.0) == 0
    assert pade_order(1e-3, 400.0) >= 1
    plant = Plant((5.63e6,), (1.0, 179.9, 16178.0, 34395.0), 1.7e-24)
    d = design(plant, complex(-22.4, 22.85), 3.0, kp=0.15)
    assert d.pade_order == 0 and np.all(np.isfinite(d.cl_den))
    m = designed_step_metrics(d)
    assert math.isfinite(m.rise_s) and math.isfinite(m.overshoot_pct)
