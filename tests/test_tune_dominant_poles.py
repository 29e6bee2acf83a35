"""Dominant pole placement (thesis ch. 6): the thesis case and the properties of the method."""

import math

import numpy as np
import pytest

from hexagcs.errors import UsageError
from hexagcs.tune.dominant_poles import (
    InfeasibleDesign,
    chain_abscissa,
    characteristic,
    design,
    equivalent_loop,
    ki_kd,
)
from hexagcs.tune.plant import Plant

# Roll model (5.3) as printed, the model chapter 6 tunes.
THESIS = Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024))


def sig(x: float, n: int = 3) -> float:
    return float(f"{x:.{n}g}")


def test_thesis_quick_design_to_three_digits():
    d = design(THESIS, -2 + 4j, 3)
    assert (sig(d.kp), sig(d.ki)) == (5.02, 13.9)  # (6.8): 5.02, 13.89
    assert sig(d.kd) == 0.659 and round(d.kd, 2) == 0.66
    # The mathematics: third pole exactly on s = -6, Gc den = (s² + 4s + 20)(s + 6).
    np.testing.assert_allclose(d.cl_den, [1, 10, 44, 120], rtol=1e-6)
    np.testing.assert_allclose(d.cl_num, [2.412e-4, 5.698, 43.40, 120.0], rtol=1e-3)
    assert sorted(np.round(d.poles, 6), key=lambda p: p.imag) == [-2 - 4j, -6, -2 + 4j]


def test_thesis_closed_loop_69_is_for_kp_505():
    # (6.9) as printed belongs to KP = 5.05 (Figure 6.2's caption), with "1.2" standing for
    # 121.x and "44.027" for 44.27; see docs/tuning.md.
    d = design(THESIS, -2 + 4j, 3, kp=5.05)
    assert [sig(c) for c in d.cl_num] == [0.000244, 5.77, 43.7, 121.0]
    assert [sig(c) for c in d.cl_den] == [1.0, 10.1, 44.3, 121.0]


def test_thesis_smooth_design_610_611():
    d = design(THESIS, -2 + 2j, 3)
    assert d.kp == pytest.approx(3.64, rel=5e-3)  # read off a root locus in the thesis
    assert d.ki == pytest.approx(5.57, rel=5e-3)
    ki, kd = ki_kd(THESIS, -2 + 2j, 3.64)
    assert sig(ki) == 5.57 and round(kd, 2) == 0.66  # (6.10) with the thesis's KP
    d = design(THESIS, -2 + 2j, 3, kp=3.64)
    # (6.11); its s³ coefficient 0.0002443 is copied from (6.9): KD·b1 gives 0.000242.
    assert [sig(c) for c in d.cl_num] == [0.000242, 5.72, 31.5, 48.2]
    assert [sig(c) for c in d.cl_den] == [1.0, 10.0, 32.1, 48.2]


@pytest.mark.parametrize("delay", [0.0, 0.03])
@pytest.mark.parametrize("lam", [-2 + 4j, -1 + 0.5j])
@pytest.mark.parametrize("kp", [0.5, 5.0, 40.0])
def test_gains_solve_characteristic_equation_at_lambda(delay, lam, kp):
    plant = THESIS.with_delay(delay)
    ki, kd = ki_kd(plant, lam, kp)
    f = kp + ki / lam + kd * lam
    for s in (lam, lam.conjugate()):
        assert abs(1 + (kp + ki / s + kd * s) * plant(s)) < 1e-10
    assert abs(1 + f * plant(lam)) < 1e-10


@pytest.mark.parametrize("delay", [0.0, 0.02, 0.08])
def test_kp_is_the_smallest_meeting_the_rule(delay):
    plant = THESIS.with_delay(delay)
    d = design(plant, -2 + 4j, 3)
    assert d.abscissa < -6.0
    assert d.abscissa == pytest.approx(-6.0, abs=1e-6)
    smaller = design(plant, -2 + 4j, 3, kp=d.kp * (1 - 1e-3), order=d.pade_order)
    assert smaller.abscissa >= -6.0  # a slightly smaller KP breaks the rule
    larger = design(plant, -2 + 4j, 3, kp=d.kp * (1 + 1e-3), order=d.pade_order)
    assert larger.abscissa < -6.0


def test_delay_changes_the_gains():
    d0 = design(THESIS, -2 + 4j, 3)
    d1 = design(THESIS.with_delay(0.05), -2 + 4j, 3)
    assert d1.pade_order >= 1
    assert d1.kp < d0.kp - 0.5 and d1.ki < d0.ki - 2
    assert abs(d1.kd - d0.kd) > 0.05


def test_delayed_boundary_pole_is_a_root_of_the_quasi_polynomial():
    plant = THESIS.with_delay(0.05)
    d = design(plant, -2 + 4j, 3)

    def h(s):  # s·D + (KD s² + KP s + KI)·N·e^(−Td s), exact delay
        c = np.polyval([d.kd, d.kp, d.ki], s) * np.polyval(plant.N, s)
        return s * np.polyval(plant.D, s) + c * np.exp(-plant.delay * s)

    scale = abs(-6 * np.polyval(plant.D, -6.0))
    assert abs(h(-6.0)) < 1e-4 * scale
    # and λ itself is exact
    assert abs(h(d.lam)) < 1e-9 * abs(d.lam * np.polyval(plant.D, d.lam))


def test_equivalent_loop_67_gives_the_closed_loop_poles():
    d = design(THESIS, -2 + 4j, 3)
    num, den = equivalent_loop(THESIS, d.lam)
    poles = np.roots(np.polyadd(den, d.kp * num))
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(d.poles), atol=1e-8)
    # λ is a zero of G̃'s numerator and of its denominator's residual P0
    p0, p1 = characteristic(THESIS, d.lam, 0)
    assert abs(np.polyval(p1, d.lam)) < 1e-9 and abs(np.polyval(p0, d.lam)) < 1e-9


def test_nearest_zero_reported_with_distance():
    d = design(THESIS, -2 + 4j, 3)
    z, dist = d.nearest_zeros[0]
    assert z == pytest.approx(-3.809 + 2.561j, abs=1e-3)
    assert dist == pytest.approx(abs(z - (-2 + 4j)))


def test_neutral_chain_abscissa():
    plant = THESIS.with_delay(0.05)
    assert chain_abscissa(THESIS, 5, 13, 0.66) == -math.inf
    expected = math.log(0.66 * 0.0003662) / 0.05
    assert chain_abscissa(plant, 5, 13, 0.66) == pytest.approx(expected)
    biproper = Plant((1.0, 1.0), (1.0, 2.0), 0.01)
    assert chain_abscissa(biproper, 1, 1, 0.1) == math.inf


def test_infeasible_and_bad_inputs():
    with pytest.raises(InfeasibleDesign, match="no KP"):
        design(THESIS.with_delay(0.3), -2 + 4j, 3)
    with pytest.raises(UsageError):
        design(THESIS, -2 + 0j, 3)
    with pytest.raises(UsageError):
        design(THESIS, 1 + 1j, 3)
    with pytest.raises(UsageError):
        design(THESIS, -2 + 4j, 1.0)


@pytest.mark.parametrize("delay", [0.02, 0.1])
def test_default_pade_order_is_adequate(delay):
    plant = THESIS.with_delay(delay)
    d = design(plant, -2 + 4j, 3)
    fine = design(plant, -2 + 4j, 3, order=10)
    assert d.kp == pytest.approx(fine.kp, rel=1e-4)
    assert d.ki == pytest.approx(fine.ki, rel=1e-4)
    assert d.kd == pytest.approx(fine.kd, rel=1e-4)


@pytest.mark.parametrize(
    "plant, lam, m",
    [
        (Plant((8.649,), (1.0, 4.303, 0.6024)), complex(-2.1, 2.14), 3.0),  # (5.5)
        (Plant((8.649,), (1.0, 4.303, 0.6024), delay=1 / 60), complex(-2.8, 2.86), 3.0),
        # a smoke-campaign ARX: a spurious unstable pole, equal degrees in the delayed term
        (Plant((0.02044, 1.4508, 31.747), (1.0, 20.716, 97.389, -63.380), delay=1 / 60),
         complex(-4.2, 4.28), 2.0),
        (Plant((0.004117, 0.273), (1.0, 3.081, 0.6985), delay=0.02), complex(-1.4, 1.43), 1.5),
        # a fast pair on a delayed ArduCopter-like plant: a high Padé order, coefficients
        # 1e15 apart (the batched path once sent every large KP down the scalar one)
        (Plant((46822.0,), (1.0, 132.1, 269.2), delay=0.008), complex(-28.0, 28.0), 3.0),
    ],
)  # fmt: skip
def test_batched_rule_slack_matches_the_scalar_reference(plant, lam, m):
    from hexagcs.tune.dominant_poles import _rule_slack, _rule_slacks, default_pade_order

    order = default_pade_order(plant, lam, m)
    p0, p1 = characteristic(plant, lam, order)
    bound = m * lam.real
    kps = np.concatenate([[0.0], np.geomspace(1e-6, 1e4, 300)]) / abs(complex(plant(lam)))
    batched = _rule_slacks(plant, lam, kps, bound, p0, p1)
    scalar = np.array([_rule_slack(plant, lam, float(k), bound, p0, p1) for k in kps])
    assert np.array_equal(np.isinf(batched), np.isinf(scalar))
    fin = np.isfinite(scalar)
    assert batched[fin] == pytest.approx(scalar[fin], rel=1e-7, abs=1e-7)
    assert np.array_equal(batched < 0, scalar < 0)
