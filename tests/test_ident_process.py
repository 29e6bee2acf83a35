"""Process models: the closed modal form and its analytic Jacobian against the reference
discretisation (``c2d_zoh``) and against differences of the residuals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.process import (
    ProcessType,
    _Problem,
    modal_sensitivities,
    process_polynomials,
    procest,
)

TS = 0.02
N = 800
CASES = [
    ("P1", [0.1]),
    ("P2", [0.3, 0.05]),
    ("P1D", [0.1, 0.033]),  # a fractional delay: 1.65 samples
    ("P2DI", [0.2, 0.04, 0.051]),
    ("P3DIZ", [0.5, 0.1, 0.03, 0.047, 0.2]),
    ("P1Z", [0.1, 0.3]),  # feeds its input straight through
    ("P2Z", [0.3, 0.05, -0.1]),  # a right-half-plane zero
    ("P1I", [0.07]),
    ("P2IZ", [0.3, 0.05, 0.1]),
]


def _input() -> np.ndarray:
    return np.random.default_rng(1).standard_normal(N)


@pytest.mark.parametrize(("kind", "x"), CASES)
def test_modal_form_is_the_zoh_discretisation(kind, x):
    pt, u = ProcessType.parse(kind), _input()
    sim, _, _ = modal_sensitivities(pt, np.array(x), u, TS)
    num, den, delay = process_polynomials(pt, np.concatenate(([1.0], x)))
    b, f = c2d_zoh(num, den, delay, TS)
    ref = signal.lfilter(b, f, u)
    assert np.max(np.abs(sim - ref)) <= 1e-9 * np.max(np.abs(ref))


def _central(fun, x: np.ndarray) -> np.ndarray:
    h = 1e-5 * np.abs(x)
    cols = [
        (fun(x + h[i] * e) - fun(x - h[i] * e)) / (2 * h[i]) for i, e in enumerate(np.eye(x.size))
    ]
    return np.column_stack(cols)


@pytest.mark.parametrize(("kind", "x"), CASES)
def test_analytic_jacobian_agrees_with_differences(kind, x):
    pt, u, x = ProcessType.parse(kind), _input(), np.array(x)
    # output of the model itself, an initial transient and a little noise: near the
    # optimum, where the variable-projection Jacobian (Kaufman's form) is the exact one
    sim, d_sim, free = modal_sensitivities(pt, x, u, TS)
    noise = 1e-4 * np.random.default_rng(2).standard_normal(N)
    y = 2.0 * sim + 0.3 * free.responses(N)[:, 0] + noise
    prob = _Problem(pt, u, y, TS)
    assert np.allclose(d_sim, _central(lambda z: modal_sensitivities(pt, z, u, TS)[0], x),
                       rtol=0, atol=1e-6 * np.max(np.abs(d_sim)))  # fmt: skip
    jac = prob.jacobian(x)
    ref = _central(lambda z: prob.full(z, gain_free=True)[0], x)
    assert np.max(np.abs(jac - ref)) <= 1e-3 * np.max(np.abs(ref))


def test_coinciding_poles_and_delayed_feedthrough_fall_back_to_differences():
    u = _input()
    assert modal_sensitivities(ProcessType.parse("P2"), np.array([0.1, 0.1]), u, TS) is None
    assert modal_sensitivities(ProcessType.parse("P1DZ"), np.array([0.1, 0.03, 0.2]), u, TS) is None
    # the search starts on such points (equal time constants on its grid) and still fits
    y = signal.lfilter(*c2d_zoh([4.0], [0.01, 0.2, 1.0], 0.0, TS), u)
    m = procest(u, y, TS, "P2")
    assert m.converged and np.allclose(sorted(m.params[1:]), [0.1, 0.1], rtol=1e-3)
    assert m.params[0] == pytest.approx(4.0, rel=1e-4)
