import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.orders import information_criteria, select_orders
from hexagcs.ident.preprocess import IdData, prepare
from hexagcs.ident.synthetic import exp_chirp, plant_data


def arx_data(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    a, b = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5]
    return u, signal.lfilter(b, a, u) + signal.lfilter([1.0], a, 0.05 * rng.standard_normal(n))


def test_information_criteria_formulas():
    v, d, n = 0.25, 4, 1000
    c = information_criteria(v, d, n)
    assert c["aic"] == pytest.approx(n * np.log(v) + 2 * d + n * (np.log(2 * np.pi) + 1))
    assert c["fpe"] == pytest.approx(v * (1 + d / n) / (1 - d / n))
    assert c["bic"] == pytest.approx(n * np.log(v) + d * np.log(n) + n * (np.log(2 * np.pi) + 1))


@pytest.mark.parametrize("criterion", ["aic", "fpe", "bic"])
def test_true_arx_order_is_chosen_on_clean_data(criterion):
    u, y = arx_data()
    sel = select_orders(u, y, 0.02, criterion=criterion)
    assert sel.orders == {"na": 2, "nb": 2, "nk": 1}
    assert sel.table[0]["orders"] == sel.orders
    assert sel.model.orders == sel.orders
    assert len(sel.table) == sum(1 for a in range(1, 5) for b in range(1, 5) for k in range(1, 4)
                                 if k + b - 1 <= a)  # fmt: skip


def test_sim_criterion_prefers_the_small_model_on_filtered_data():
    ts = 1 / 60
    kw = dict(noise_std=0.002, axis="roll")
    est = prepare(
        plant_data(exp_chirp(0.1, 5, 100, 60, seed=0), ts, seed=1, **kw), detrend_kind=None
    )
    val = prepare(
        plant_data(exp_chirp(0.1, 5, 60, 60, seed=2), ts, seed=3, **kw), detrend_kind=None
    )
    sel = select_orders(est.u, est.y, ts, criterion="sim", validation=(val.u, val.y))
    assert sel.orders == {"na": 2, "nb": 2, "nk": 1}
    assert all("fit_val" in r for r in sel.table)


def test_sim_needs_validation_and_unknown_criterion_fails():
    u, y = arx_data(500)
    with pytest.raises(IdentError, match="needs validation"):
        select_orders(u, y, 0.02, criterion="sim")
    with pytest.raises(IdentError, match="unknown criterion"):
        select_orders(u, y, 0.02, criterion="cv")


def _closed_loop_unstable(seed, duration):
    """Closed-loop data of the unstable real-flight roll model (5.9) under a P controller."""
    ts, kp = 1 / 60, 3.0
    b, f = c2d_zoh([0.004469, 0.812, 49.02], [1, 4.362, 147.1, -147.2], 0.0, ts)
    r = 0.3 * exp_chirp(0.1, 5, duration, 60, seed=seed)
    rng = np.random.default_rng(seed + 100)
    n_u, n_y = 0.01 * rng.standard_normal(r.size), 0.001 * rng.standard_normal(r.size)

    def delay1(x):
        return np.concatenate(([0.0], x[:-1]))

    # u = r + n_u − kp·(y + n_y) one sample earlier, y = (B/F)·u
    bz = np.pad(b, (0, max(f.size - b.size + 1, 0)))
    fz = np.pad(f, (0, bz.size - f.size))
    y = signal.lfilter(b, fz + kp * np.concatenate(([0.0], bz[:-1])), r + n_u - kp * delay1(n_y))
    u = r + n_u - kp * delay1(y + n_y)
    return IdData.from_arrays(u, y + n_y, ts, axis="roll")


def test_information_criterion_keeps_an_unstable_pole_that_sim_misses():
    est, val = (prepare(_closed_loop_unstable(s, d)) for s, d in ((0, 120), (1, 60)))
    true_pole = np.exp(0.98 / 60)  # the right half-plane pole of (5.9), s ≈ +0.98
    aic = select_orders(est.u, est.y, est.Ts, criterion="aic")
    poles = np.abs(aic.model.poles())
    assert poles.max() == pytest.approx(true_pole, abs=2e-3)
    # the correct model's simulation diverges, so the validation simulation fit chooses
    # another model: docs/identification.md tells users of unstable plants to use AIC
    sim = select_orders(est.u, est.y, est.Ts, criterion="sim", validation=(val.u, val.y))
    real = sim.model.poles()[np.abs(sim.model.poles().imag) < 1e-9].real
    assert not np.any(np.abs(real - true_pole) < 2e-3)
