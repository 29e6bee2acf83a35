"""What the parameter covariance of a model means for its continuous form and responses.

Every estimator leaves the covariance of its parameters in the model (λ(ΦᵀΦ)⁻¹ for least
squares, λ(JᵀJ)⁻¹ with the Jacobian of the prediction errors for the iterative ones, as
MATLAB's ``getcov``). This module carries it, to first order, through the maps that matter
downstream (Gauss's approximation formula, the linearisation MATLAB's ``showConfidence``
uses): Cov(f(θ)) ≈ J Cov(θ) Jᵀ with J = ∂f/∂θ by central differences at the estimate,
for

* the continuous transfer function the ZOH ``d2c`` gives (numerator and denominator
  coefficients, :func:`continuous_covariance`);
* the frequency response, as standard deviations of magnitude (dB) and phase (°)
  (:func:`frequency_band`);
* the step response (:func:`step_band`).

The continuous delay of a model (with the hold correction identification applies) is
kept as it is: a perturbed parameter vector moves the poles, zeros and gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexagcs.ident.model import ContinuousModel, Model

#: Relative step of the central differences (of |θ|, at least 1e-10 absolutely).
REL_STEP = 1e-6


def model_at(model: Model, theta: np.ndarray) -> ContinuousModel:
    """The continuous model the parameters ``theta`` (ordered as ``param_names``) give."""
    from hexagcs.ident.d2c import d2c_tf
    from hexagcs.ident.structures import get as get_structure

    theta = np.asarray(theta, dtype=float)
    delay = model.continuous.delay if model.continuous is not None else None
    at = get_structure(model.structure).continuous_at
    if at is not None:
        # continuous parameters of their own (a frequency-domain fit); the delay keeps the
        # hold correction identification added
        g, g0 = at(model, theta), at(model, model.params)
        if delay is not None:
            g = ContinuousModel(g.num, g.den, g.delay + (delay - g0.delay))
        return g
    if model.structure == "process":
        from hexagcs.ident.process import ProcessType, process_tf

        ptype = ProcessType.parse(model.orders["type"])
        g = process_tf(ptype, theta)
        if delay is not None:
            g0 = process_tf(ptype, model.params)
            g = ContinuousModel(g.num, g.den, g.delay + (delay - g0.delay))
        return g
    polys = _polynomials(model, theta)
    g = d2c_tf(polys["b"], np.convolve(polys["a"], polys["f"]), model.Ts)
    if delay is not None:
        g = ContinuousModel(g.num, g.den, delay)
    return g


def _polynomials(model: Model, theta: np.ndarray) -> dict[str, np.ndarray]:
    """a, b, f of a polynomial model with its parameters replaced by ``theta``."""
    out = {"a": model.a.copy(), "b": model.b.copy(), "f": model.f.copy()}
    nk = model.nk
    for name, value in zip(model.param_names, theta, strict=True):
        poly, k = name[0], int(name[1:])
        if poly in out:
            out[poly][nk + k - 1 if poly == "b" else k] = value
    return out


def jacobian(f, theta: np.ndarray) -> np.ndarray:
    """∂f/∂θ of a vector function by central differences, one column per parameter."""
    theta = np.asarray(theta, dtype=float)
    h = np.maximum(REL_STEP * np.abs(theta), 1e-10)
    cols = []
    for i in range(theta.size):
        up, dn = theta.copy(), theta.copy()
        up[i] += h[i]
        dn[i] -= h[i]
        cols.append((np.asarray(f(up)) - np.asarray(f(dn))) / (2.0 * h[i]))
    return np.stack(cols, axis=-1)


def propagate(model: Model, f) -> tuple[np.ndarray, np.ndarray]:
    """Value of ``f(θ)`` at the estimate and its covariance J Cov(θ) Jᵀ."""
    cov = model.covariance
    if cov is None or cov.shape != (model.n_params,) * 2:
        raise ValueError(f"{model.name}: no parameter covariance")
    value = np.asarray(f(model.params))
    jac = jacobian(f, model.params).reshape(value.size, -1)
    return value, jac @ cov @ jac.T


@dataclass(frozen=True)
class ContinuousUncertainty:
    """Covariance of the continuous coefficients ``[num…, den[1:]…]`` (den is monic)."""

    num: np.ndarray
    den: np.ndarray
    covariance: np.ndarray

    @property
    def num_std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance)[: self.num.size], 0, None))

    @property
    def den_std(self) -> np.ndarray:
        """Standard deviations of ``den[1:]`` (the leading 1 is exact)."""
        return np.sqrt(np.clip(np.diag(self.covariance)[self.num.size :], 0, None))

    def as_dict(self) -> dict[str, list]:
        return {
            "num_std": self.num_std.tolist(),
            "den_std": [0.0, *self.den_std.tolist()],
            "covariance": self.covariance.tolist(),
        }


def continuous_covariance(model: Model) -> ContinuousUncertainty:
    """The parameter covariance carried through d2c (or the process-model form)."""
    g0 = model_at(model, model.params)
    nn, nd = g0.num.size, g0.den.size

    def coeffs(theta: np.ndarray) -> np.ndarray:
        g = model_at(model, theta)
        num = np.concatenate((np.zeros(max(0, nn - g.num.size)), g.num))[-nn:]
        return np.concatenate((num, g.den[1:nd]))

    _, cov = propagate(model, coeffs)
    return ContinuousUncertainty(g0.num, g0.den, cov)


def frequency_band(model: Model, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Standard deviations of the magnitude (dB) and phase (°) of the continuous model.

    Linearised in log-magnitude and phase (ln G = ln|G| + j∠G), so a band is symmetric in
    dB and degrees, as MATLAB draws it.
    """
    w = np.asarray(w, dtype=float)
    g0 = model_at(model, model.params).freqresp(w)

    def logresp(theta: np.ndarray) -> np.ndarray:
        # ln(G/G0): its real part is the change of ln|G|, its imaginary part that of the
        # phase, both free of the ±π branch of the phase itself.
        r = np.log(model_at(model, theta).freqresp(w) / g0)
        return np.concatenate((r.real, r.imag))

    _, cov = propagate(model, logresp)
    var = np.clip(np.diag(cov), 0, None)
    n = w.size
    return 20.0 / np.log(10.0) * np.sqrt(var[:n]), np.degrees(np.sqrt(var[n:]))


def step_response(g: ContinuousModel, t: np.ndarray) -> np.ndarray:
    """Unit-step response of ``g`` at the uniform times ``t`` (from 0).

    A step is held between samples, so the exact ZOH discretisation (fractional delay
    included) gives the continuous response at the samples exactly.
    """
    from scipy import signal

    from hexagcs.ident.d2c import c2d_zoh

    t = np.asarray(t, dtype=float)
    if t.size < 2 or t[0] != 0 or not np.allclose(np.diff(t), t[1] - t[0]):
        raise ValueError("step_response wants uniform times from 0")
    b, f = c2d_zoh(g.num, g.den, g.delay, float(t[1] - t[0]))
    return signal.lfilter(b, f, np.ones_like(t))


def step_band(model: Model, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-step response of the continuous model on ``t`` and its standard deviation."""
    value, cov = propagate(model, lambda th: step_response(model_at(model, th), t))
    return value, np.sqrt(np.clip(np.diag(cov), 0, None))
