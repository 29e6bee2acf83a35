"""Model validation: simulation, k-step-ahead prediction, fit % and residual analysis.

Fit % is MATLAB ``compare``'s normalised root mean square measure,
fit = 100·(1 − ‖y − ŷ‖ / ‖y − ȳ‖), for ŷ simulated (infinite horizon) or predicted k
steps ahead. As ``compare`` does by default, the model output starts from the initial state
that fits the record best; ``compare`` here also estimates constant offsets of the input
and the output, so the fit does not depend on which constants were subtracted from the
record (see ``compare``). The residual tests are those of Appendix B, (B.1)–(B.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import lstsq_tall, vdot
from hexagcs.ident.model import Model

#: Two-sided 99 % quantile of the standard normal distribution.
Z99 = 2.5758293035489
#: How a fit's model output starts, as ``initial_label`` names it: at rest, from the
#: estimated initial state (MATLAB compare's InitialCondition 'e'), or from the estimated
#: state with estimated constant input and output offsets.
INITIAL_LABELS = ("zero", "state", "state+offsets")
#: The same in words, for reports.
INITIAL_TEXT = {
    "zero": "model output from rest",
    "state": "model output from the least-squares initial state",
    "state+offsets": "model output from the least-squares initial state and input and "
    "output offsets",
}


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """MATLAB ``compare`` fit: 100·(1 − ‖y − ŷ‖₂ / ‖y − mean(y)‖₂), in percent.

    100 is a perfect match, 0 is no better than the mean, and it is negative when worse;
    −inf when the model output overflowed (an unstable model simulated over a long record).
    """
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.shape != yhat.shape:
        raise IdentError(f"fit: y has {y.size} samples, the model output {yhat.size}")
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        raise IdentError("fit: the measured output is constant")
    if not np.all(np.isfinite(yhat)):
        return float("-inf")  # a diverging (unstable) simulation
    with np.errstate(over="ignore"):
        return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


def free_responses(num: np.ndarray, den: np.ndarray, n: int) -> np.ndarray:
    """Basis of the filter's possible transients over ``n`` samples, one column per state.

    A filter at rest before t = 0 has zero transient; its state at t = 0 comes from inputs at
    t = −1, −2, …, whose effect on the output is the impulse response shifted left. Column j
    is g(t + j), j = 1 … order: one filtering pass instead of one per state.
    """
    order = max(num.size, den.size) - 1
    if order <= 0:
        return np.zeros((n, 0))
    imp = np.zeros(n + order)
    imp[0] = 1.0
    g = signal.lfilter(num, den, imp)
    return np.lib.stride_tricks.sliding_window_view(g[1:], n)[:order].T


def predictor_filters(model: Model, k: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of L = W_k = H̄_k·A·D/C, the k-step predictor's filter.

    With H = C/(A·D) and H̄_k its impulse response truncated to k terms,
    ŷ(t|t−k) = W_k·G·u(t) + (1 − W_k)·y(t) (Ljung, System Identification, ch. 3).
    k = None means simulation (W = 1). Returns ``(l_num, c)``.
    """
    if k is None:
        return np.ones(1), np.ones(1)
    if k < 1:
        raise IdentError(f"prediction horizon must be at least 1, got {k}")
    imp = np.zeros(k)
    imp[0] = 1.0
    hbar = signal.lfilter(model.h_num, model.h_den, imp)
    return np.convolve(hbar, model.h_den), model.c


def initial_label(initial: str, offsets: bool) -> str:
    """The name in ``INITIAL_LABELS`` of a fit computed with ``initial`` and ``offsets``."""
    if initial == "zero":
        return "zero"
    return "state+offsets" if offsets else "state"


def predict(
    model: Model, u: np.ndarray, y: np.ndarray, k: int | None = 5, initial: str = "estimate",
    offsets: bool = False,
) -> np.ndarray:  # fmt: skip
    """k-step-ahead prediction ŷ(t|t−k) of a polynomial model; ``k=None`` simulates.

    Computed as ŷ = y + W_k·(G·u − y) (see ``predictor_filters``), which equals MATLAB
    ``predict`` for polynomial models: k = 1 gives the one-step predictor y − ε and k → ∞
    the simulation G·u.

    Parameters
    ----------
    initial
        ``"zero"``: all filters start at rest. ``"estimate"`` (MATLAB ``compare``'s default):
        the initial filter states are the least-squares fit of the transient to the data, so
        a model is not blamed for not knowing the state at t = 0.
    offsets
        With ``initial="estimate"``, also estimate constants δu, δy such that the model
        describes y − δy = G·(u + δu) + H·e (MATLAB's InputOffset and OutputOffset): the
        operating point of the record, whatever constants were removed from it before.
    """
    if initial not in ("zero", "estimate"):
        raise IdentError(f"initial must be 'zero' or 'estimate', got {initial!r}")
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        return _predict(model, u, y, k, initial, offsets)


def _predict(
    model: Model, u: np.ndarray, y: np.ndarray, k: int | None, initial: str, offsets: bool
) -> np.ndarray:
    gden = model.g_den
    gu = signal.lfilter(model.b, gden, u)
    lnum, lden = predictor_filters(model, k)
    yhat = y + signal.lfilter(lnum, lden, gu - y)
    if initial == "zero" or not np.all(np.isfinite(yhat)):
        return yhat  # an unstable simulation that overflowed has no meaningful transient fit
    n = y.size
    cols = []
    g_free = free_responses(model.b, gden, n)
    for i in range(g_free.shape[1]):
        cols.append(signal.lfilter(lnum, lden, g_free[:, i]))
    if k is not None:
        l_free = free_responses(lnum, lden, n)
        cols.extend(l_free.T)
    if offsets:
        # y − δy = G·(u + δu) + H·e gives ŷ = y + L·(G·u − y) + δu·L·G·1 + δy·L·1.
        # For a model without a pole at z = 1, G·1 lies in the span of 1 and the free
        # responses (the least squares drops what is dependent); with an integrator it is a
        # ramp, which no initial state gives.
        ones = np.ones(n)
        cols.append(signal.lfilter(lnum, lden, signal.lfilter(model.b, gden, ones)))
        cols.append(signal.lfilter(lnum, lden, ones))
    if not cols:
        return yhat
    basis = np.column_stack(cols)
    if not np.all(np.isfinite(basis)):
        return yhat
    _, rest = lstsq_tall(basis, y - yhat)
    return y - rest


def simulate(model: Model, u: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
    """Simulated output G·u; with ``y`` the initial state is estimated from it."""
    if y is None:
        return signal.lfilter(model.b, model.g_den, np.asarray(u, dtype=float))
    return predict(model, u, y, k=None, initial="estimate")


def residuals(model: Model, u: np.ndarray, y: np.ndarray, initial: str = "estimate") -> np.ndarray:
    """Prediction errors (B.1): ε = y − ŷ(t|t−1) = H⁻¹(y − G·u).

    The initial state is estimated as in ``predict`` so that a slow pole's start-up transient
    does not dominate the correlation tests; ``initial="zero"`` starts at rest.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    return y - predict(model, u, y, k=1, initial=initial)


def compare(
    model: Model, u: np.ndarray, y: np.ndarray, k: int | None = None, initial: str = "estimate",
    offsets: bool = False,
) -> tuple[float, np.ndarray]:  # fmt: skip
    """Fit % and model output for simulation (``k=None``) or k-step prediction.

    The initial state is estimated by least squares, as MATLAB ``compare`` does by default
    (``initial="estimate"``); that is right for data given at their operating point. For a
    record whose means were removed pass ``offsets=True``: the means of a finite record
    are not its operating point (with slow poles the mean of y is not the response to the
    mean of u), so y − ȳ ≠ G·(u − ū) plus any transient, and a doublet record from rest
    lost 4–9 points of fit that way. With the input and output offsets estimated too, the
    fit is the same whatever constants were subtracted from u and y: for a record from rest
    at zero it is the fit of the record as recorded (up to what the two constants take
    from the noise), for one under way that of its operating point.
    """
    yhat = predict(model, u, y, k=k, initial=initial, offsets=offsets)
    return fit_percent(y, yhat), yhat


def covariance(x: np.ndarray, z: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Sample cross-covariance R_xz(τ) = (1/N)·Σ_t x(t+τ)·z(t) for each τ in ``lags``.

    The sum runs over the t where both samples exist and is divided by N, not by the number
    of terms: the biased estimate of (B.2) and (B.4), which is what the bounds assume.
    """
    n = x.size
    out = np.empty(len(lags))
    for i, tau in enumerate(lags):
        tau = int(tau)
        if tau >= 0:
            out[i] = vdot(x[tau:], z[: n - tau]) if tau < n else 0.0
        else:
            out[i] = vdot(x[: n + tau], z[-tau:]) if -tau < n else 0.0
    return out / n


def cross_bound(eps: np.ndarray, u: np.ndarray, M: int) -> float:
    """3·√Pr with Pr = (1/N)·Σ_{k=−M}^{M} R_ε(k)·R_u(k), (B.3) truncated at lag M.

    (B.3) sums over all lags; the sample covariances beyond the correlation time are only
    noise, so the sum stops at ``M`` (both signals' covariances are even in k).
    """
    lags = np.arange(-M, M + 1)
    pr = float(np.sum(covariance(eps, eps, lags) * covariance(u, u, lags)) / eps.size)
    return 3.0 * np.sqrt(max(pr, 0.0))


@dataclass
class ResidualAnalysis:
    """Appendix B tests of one model on one data set.

    Attributes
    ----------
    lags
        τ = −max_lag … max_lag (samples).
    r_ee
        Normalised residual auto-correlation R_εε(τ)/R_εε(0), (B.4).
    r_ee_bound
        99 % bound Z99/√N of ``r_ee`` for white residuals.
    r_eu
        Cross-covariance R_εu(τ) between residuals and input, (B.2).
    r_eu_bound
        3·√Pr from (B.3), truncated at lag ``M``.
    r_eu_norm, r_eu_norm_bound
        The same divided by √(R_ε(0)·R_u(0)), as MATLAB ``resid`` plots them.
    white
        True if |r_ee(τ)| ≤ bound for all 1 ≤ |τ| ≤ max_lag.
    independent
        True if |R_εu(τ)| ≤ 3√Pr for all τ ≥ 0. Negative lags are left out: correlation there
        shows feedback in the data rather than missing dynamics (Appendix B).
    independent_all_lags
        The same test over every lag.
    """

    lags: np.ndarray
    r_ee: np.ndarray
    r_ee_bound: float
    r_eu: np.ndarray
    r_eu_bound: float
    r_eu_norm: np.ndarray
    r_eu_norm_bound: float
    M: int
    white: bool
    independent: bool
    independent_all_lags: bool


def residual_analysis(
    model: Model, u: np.ndarray, y: np.ndarray, max_lag: int = 20, M: int | None = None
) -> ResidualAnalysis:
    """Whiteness (B.4) and input independence (B.2)–(B.3) of the prediction errors.

    Parameters
    ----------
    max_lag
        Largest |τ| tested (the thesis plots ±20 samples).
    M
        Truncation lag of the sum (B.3); defaults to ``max_lag``.
    """
    u = np.asarray(u, dtype=float)
    eps = residuals(model, u, y)
    return residual_tests(eps, u, max_lag=max_lag, M=M)


def residual_tests(
    eps: np.ndarray, u: np.ndarray, max_lag: int = 20, M: int | None = None
) -> ResidualAnalysis:
    """The tests of ``residual_analysis`` on given residuals ``eps`` and input ``u``."""
    eps = np.asarray(eps, dtype=float)
    u = np.asarray(u, dtype=float) - np.mean(u)
    n = eps.size
    M = max_lag if M is None else int(M)
    lags = np.arange(-max_lag, max_lag + 1)
    ree = covariance(eps, eps, lags)
    r0 = ree[max_lag]
    r_ee = ree / r0 if r0 > 0 else np.zeros_like(ree)
    ee_bound = Z99 / np.sqrt(n)
    r_eu = covariance(eps, u, lags)
    eu_bound = cross_bound(eps, u, M)
    scale = np.sqrt(r0 * vdot(u, u) / n)
    r_eu_norm = r_eu / scale if scale > 0 else np.zeros_like(r_eu)
    eu_norm_bound = eu_bound / scale if scale > 0 else 0.0
    off = lags != 0
    return ResidualAnalysis(
        lags=lags, r_ee=r_ee, r_ee_bound=float(ee_bound), r_eu=r_eu, r_eu_bound=eu_bound,
        r_eu_norm=r_eu_norm, r_eu_norm_bound=float(eu_norm_bound), M=M,
        white=bool(np.all(np.abs(r_ee[off]) <= ee_bound)),
        independent=bool(np.all(np.abs(r_eu[lags >= 0]) <= eu_bound)),
        independent_all_lags=bool(np.all(np.abs(r_eu) <= eu_bound)),
    )  # fmt: skip


def poles_zeros(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Discrete poles (roots of A·F) and zeros (roots of B) of G, in the z-plane."""
    return model.poles(), model.zeros()
