import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.errors import IdentError
from hexagcs.ident.orders import information_criteria, select_orders
from hexagcs.ident.preprocess import prepare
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
