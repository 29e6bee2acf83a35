"""Closed-loop identification beside the thesis's direct approach (§5.2).

The thesis identifies G from the virtual control u to the rate y as if the loop were open
(the *direct approach*). In flight u = R·r − F·y: the rate controller feeds the measured
rate, sensor noise included, back into u, so u is correlated with the output noise and a
direct estimate is biased towards −1/F where the noise is large against what the
excitation r moves (Ljung, *System Identification*, §13.4; Forssell & Ljung 1999). The
excitation r is known and uncorrelated with the noise; three ways use it:

* **indirect** (:func:`indirect_response`): the closed loop T = Y/R is estimated, and with
  the known controller (:class:`KnownLoop`, from the vehicle's parameters) the plant is
  taken out of it, G = T / (R − F·T);
* **two-stage** (:func:`two_stage`): u is projected onto the past and present of r (a
  long FIR, the first stage), and the plant is fitted as an output-error model from that
  noise-free part of u to y (Van den Hof & Schrama 1993). It needs no model of the
  controller and stays consistent when the controller saturates (its nonlinearity only
  changes the projection);
* **frequency-domain fit** (:func:`excitation_response`, :func:`fit_tf`): the frequency
  response G = P_ry / P_ru (the H1 estimates from the excitation to y and to u, whose ratio
  fed-back noise does not bias; without a recorded excitation the plain H1 = P_uy/P_uu),
  and a continuous transfer function with delay fitted to it, each frequency weighted by
  γ²/(1 − γ²), the inverse of the estimate's relative variance, as MATLAB's ``tfest`` and
  ArduPilot's WebTools weight by coherence.

Arrays in, small dataclasses and :class:`~hexagcs.ident.model.Model` out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import lstsq_tall
from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.spectra import default_nperseg

#: Largest coherence weight γ²/(1 − γ²): a few nearly perfect bins must not carry the fit.
MAX_WEIGHT = 100.0
#: Coherence under which a frequency is left out of a fit.
MIN_COHERENCE = 0.3


@dataclass(frozen=True)
class KnownLoop:
    """The onboard controller around the plant, u = R(z)·r − F(z)·y, at the loop's rate.

    ``r`` is the excitation as recorded (an angle, a rate or a controller-output value) and
    ``y`` the measured rate. Polynomials are in powers of z⁻¹ at ``ts`` (the loop period).

    Attributes
    ----------
    r_num, r_den, y_num, y_den
        R = r_num/r_den and F = y_num/y_den.
    ts
        Loop period in seconds.
    description
        What the loop is, for reports (``"hexa-sitl roll: angle P 4, rate PID 10/0/20"``).
    """

    r_num: tuple[float, ...]
    r_den: tuple[float, ...]
    y_num: tuple[float, ...]
    y_den: tuple[float, ...]
    ts: float
    description: str = ""

    def _eval(self, num, den, w: np.ndarray) -> np.ndarray:
        zi = np.exp(-1j * np.asarray(w, dtype=float) * self.ts)
        return np.polyval(np.asarray(num)[::-1], zi) / np.polyval(np.asarray(den)[::-1], zi)

    def from_r(self, w: np.ndarray) -> np.ndarray:
        """R(e^{jωTs}): u per unit of excitation with y held at zero."""
        return self._eval(self.r_num, self.r_den, w)

    def from_y(self, w: np.ndarray) -> np.ndarray:
        """F(e^{jωTs}): u per unit of −y."""
        return self._eval(self.y_num, self.y_den, w)


@dataclass(frozen=True)
class SpectralEstimate:
    """A non-parametric plant response and how far to trust each frequency.

    Attributes
    ----------
    f
        Frequencies in Hz (positive).
    H
        The plant's response estimate.
    coherence
        The squared coherence the weights come from.
    weight
        γ²/(1 − γ²) limited to :data:`MAX_WEIGHT`; 0 where γ² < :data:`MIN_COHERENCE`.
    method
        ``"excitation"`` (P_ry/P_ru), ``"h1"`` (P_uy/P_uu) or ``"indirect"``.
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    weight: np.ndarray
    method: str


def coherence_weight(coh: np.ndarray) -> np.ndarray:
    """γ²/(1 − γ²): the inverse relative variance of an averaged spectral ratio."""
    c = np.clip(np.asarray(coh, dtype=float), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        w = np.where(c < 1.0, c / np.maximum(1.0 - c, 1e-12), MAX_WEIGHT)
    return np.where(c >= MIN_COHERENCE, np.minimum(w, MAX_WEIGHT), 0.0)


def _spectra(a: np.ndarray, b: np.ndarray, fs: float, nper: int):
    f, pab = signal.csd(a, b, fs=fs, nperseg=nper)  # conj(A)·B: the ratio is B/A
    return f, pab


def _coh(a: np.ndarray, b: np.ndarray, fs: float, nper: int) -> np.ndarray:
    _, paa = signal.welch(a, fs=fs, nperseg=nper)
    _, pbb = signal.welch(b, fs=fs, nperseg=nper)
    _, pab = _spectra(a, b, fs, nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.abs(pab) ** 2 / (paa * pbb)
    return np.nan_to_num(np.clip(c, 0.0, 1.0))


def excitation_response(
    u: np.ndarray, y: np.ndarray, r: np.ndarray | None, fs: float, nperseg: int | None = None
) -> SpectralEstimate:
    """G = P_ry/P_ru with the excitation ``r``, or the H1 P_uy/P_uu without one.

    Both cross spectra with r hold only what r moved: the fed-back noise, uncorrelated
    with r, averages out of each, so the ratio is the plant even in closed loop. The
    weight is the coherence between r and y (the lower of the two ratios' coherences,
    since the excitation reaches u more cleanly than y).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    nper = nperseg or default_nperseg(u.size)
    if r is None:
        f, puu = signal.welch(u, fs=fs, nperseg=nper)
        _, puy = _spectra(u, y, fs, nper)
        coh, method = _coh(u, y, fs, nper), "h1"
        with np.errstate(divide="ignore", invalid="ignore"):
            h = puy / puu
    else:
        r = np.asarray(r, dtype=float)
        f, pru = _spectra(r, u, fs, nper)
        _, pry = _spectra(r, y, fs, nper)
        coh = np.minimum(_coh(r, y, fs, nper), _coh(r, u, fs, nper))
        method = "excitation"
        with np.errstate(divide="ignore", invalid="ignore"):
            h = pry / pru
    keep = (f > 0) & np.isfinite(h)
    return SpectralEstimate(f[keep], h[keep], coh[keep], coherence_weight(coh[keep]), method)


def indirect_response(
    y: np.ndarray, r: np.ndarray, fs: float, loop: KnownLoop, nperseg: int | None = None
) -> SpectralEstimate:
    """The indirect approach: T = P_ry/P_rr, then G = T / (R − F·T) with the known loop.

    From u = R·r − F·y and y = G·u the closed loop is T = G·R/(1 + G·F); solved for G.
    Only r and y are used: the controller's output is what the parameters say it is.
    """
    y = np.asarray(y, dtype=float)
    r = np.asarray(r, dtype=float)
    nper = nperseg or default_nperseg(y.size)
    f, prr = signal.welch(r, fs=fs, nperseg=nper)
    _, pry = _spectra(r, y, fs, nper)
    coh = _coh(r, y, fs, nper)
    w = 2 * np.pi * f
    with np.errstate(divide="ignore", invalid="ignore"):
        t = pry / prr
        g = t / (loop.from_r(w) - loop.from_y(w) * t)
    keep = (f > 0) & np.isfinite(g)
    return SpectralEstimate(f[keep], g[keep], coh[keep], coherence_weight(coh[keep]), "indirect")


@dataclass(frozen=True)
class TfFit:
    """A continuous transfer function with delay fitted to a frequency response.

    Attributes
    ----------
    num, den
        Descending powers of s; ``den`` monic.
    delay
        Seconds.
    theta, names
        The fitted parameters (coefficients in s/ω0, then the delay) and their names.
    covariance
        Of ``theta``: σ²(JᵀJ)⁻¹ at the optimum, σ² the weighted residual variance. Welch
        bins overlap, so this is a rough, somewhat optimistic measure.
    w0
        The frequency (rad/s) the coefficients are scaled by.
    n_poles, n_zeros
        The orders.
    cost
        Weighted mean squared log error.
    """

    num: np.ndarray
    den: np.ndarray
    delay: float
    theta: np.ndarray
    names: list[str]
    covariance: np.ndarray
    w0: float
    n_poles: int
    n_zeros: int
    cost: float

    @property
    def continuous(self) -> ContinuousModel:
        return ContinuousModel(self.num, self.den, self.delay)


def tf_from_theta(theta: np.ndarray, n_poles: int, n_zeros: int, w0: float):
    """(num, den, delay) in s from scaled coefficients [b_m … b_0, a_{n−1} … a_0, τ]."""
    theta = np.asarray(theta, dtype=float)
    b = theta[: n_zeros + 1]
    a = np.concatenate(([1.0], theta[n_zeros + 1 : n_zeros + 1 + n_poles]))
    # B(s/ω0)/A(s/ω0): coefficient of s^k is c_k/ω0^k; make the denominator monic in s
    num = b * w0 ** -np.arange(n_zeros, -1, -1.0)
    den = a * w0 ** -np.arange(n_poles, -1, -1.0)
    scale = den[0]
    return num / scale, den / scale, float(theta[-1])


def fit_tf(
    f: np.ndarray, H: np.ndarray, weight: np.ndarray, n_poles: int, n_zeros: int,
    hold_ts: float = 0.0, max_delay: float = 0.1, stable: bool = False,
) -> TfFit:  # fmt: skip
    """Fit G(s)·e^(−τs) of ``n_poles`` poles and ``n_zeros`` zeros to ``H`` at ``f`` (Hz).

    Minimises Σ w·|ln(G·Z/H)|², the squared error in log magnitude (nepers) and phase
    (radians) alike, so a fit is judged as dB and degrees are; Z is the zero-order hold of
    ``hold_ts`` (the data's sample time: the sampled input was held, which lags the
    sampled response by half a sample). Starting values: Levy's linear fit, reweighted as
    Sanathanan–Koerner, on a grid of delays; then Levenberg–Marquardt on everything.

    Raises
    ------
    IdentError
        With fewer weighted frequencies than parameters.
    """
    if n_zeros >= n_poles + 1 or n_poles < 1 or n_zeros < 0:
        raise IdentError(f"a transfer function with {n_poles} poles and {n_zeros} zeros")
    keep = np.asarray(weight) > 0
    f, H, wt = np.asarray(f)[keep], np.asarray(H)[keep], np.asarray(weight)[keep]
    n_par = n_poles + n_zeros + 2
    if f.size < n_par + 2:
        raise IdentError(f"too few excited frequencies ({f.size}) for {n_par} parameters")
    w = 2 * np.pi * f
    w0 = float(np.exp(np.mean(np.log(w))))
    s = 1j * w / w0
    zoh = np.ones_like(s) if hold_ts <= 0 else (1 - np.exp(-1j * w * hold_ts)) / (1j * w * hold_ts)
    target = H / zoh
    sq = np.sqrt(wt)

    def residual(theta: np.ndarray) -> np.ndarray:
        b = theta[: n_zeros + 1]
        a = np.concatenate(([1.0], theta[n_zeros + 1 : -1]))
        g = np.polyval(b, s) / np.polyval(a, s) * np.exp(-1j * w * theta[-1])
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.log(g / target)
        e = np.where(np.isfinite(e), e, 10.0)
        # the phase error wraps into (−π, π]: a fit is never rewarded for a whole turn
        return np.concatenate((sq * e.real, sq * e.imag))

    powers_b = s[:, None] ** np.arange(n_zeros, -1, -1)  # d B/d b_k
    powers_a = s[:, None] ** np.arange(n_poles - 1, -1, -1)  # d A/d a_k (a_0 = 1 fixed)

    def jacobian(theta: np.ndarray) -> np.ndarray:
        # d ln G/d b = s^k/B, d ln G/d a = −s^k/A, d ln G/d τ = −jω: finite differences
        # took a step per parameter for what the fit has in closed form
        b = theta[: n_zeros + 1]
        a = np.concatenate(([1.0], theta[n_zeros + 1 : -1]))
        with np.errstate(divide="ignore", invalid="ignore"):
            bs, as_ = np.polyval(b, s), np.polyval(a, s)
            d = np.hstack((powers_b / bs[:, None], -powers_a / as_[:, None], -1j * w[:, None]))
            g = bs / as_ * np.exp(-1j * w * theta[-1])
            ok = np.isfinite(np.log(g / target)) & np.all(np.isfinite(d), axis=1)
        d = np.where(ok[:, None], d, 0.0) * sq[:, None]  # where the residual is held at 10
        return np.vstack((d.real, d.imag))

    best = None
    for tau in np.linspace(0.0, max_delay, 11):
        theta0 = _levy(s, target * np.exp(1j * w * tau), wt, n_poles, n_zeros)
        if theta0 is None:
            continue
        x0 = np.append(theta0, tau)
        c = float(np.sum(residual(x0) ** 2))
        if best is None or c < best[0]:
            best = (c, x0)
    if best is None:
        raise IdentError("no starting point for the frequency-domain fit")
    lo = np.full(n_par, -np.inf)
    hi = np.full(n_par, np.inf)
    lo[-1], hi[-1] = 0.0, max_delay
    x0 = best[1].copy()
    if stable:
        # the denominator's coefficients kept ≥ 0: necessary for its poles to be stable,
        # and for one or two poles sufficient
        lo[n_zeros + 1 : -1] = 0.0
        x0[n_zeros + 1 : -1] = np.maximum(x0[n_zeros + 1 : -1], 1e-9)
    x0[-1] = min(max(x0[-1], 1e-6), max_delay - 1e-6)
    res = optimize.least_squares(residual, x0, jac=jacobian, bounds=(lo, hi), method="trf",
                                 x_scale="jac", ftol=1e-10, xtol=1e-10,
                                 max_nfev=200 * n_par)  # fmt: skip
    jac = res.jac
    dof = max(2 * f.size - n_par, 1)
    sigma2 = float(np.sum(res.fun**2)) / dof
    cov = sigma2 * np.linalg.pinv(jac.T @ jac)
    num, den, delay = tf_from_theta(res.x, n_poles, n_zeros, w0)
    names = ([f"b{k}" for k in range(n_zeros, -1, -1)]
             + [f"a{k}" for k in range(n_poles - 1, -1, -1)] + ["Td"])  # fmt: skip
    return TfFit(num, den, delay, res.x, names, cov, w0, n_poles, n_zeros,
                 float(np.sum(res.fun**2) / np.sum(wt)))  # fmt: skip


def _levy(s, h, wt, n_poles, n_zeros, iterations: int = 6):
    """Sanathanan–Koerner iterations of Levy's linear fit A(s)·H ≈ B(s), A monic."""
    prev = np.ones(s.size, dtype=complex)
    theta = None
    for _ in range(iterations):
        cols = [s**k for k in range(n_zeros, -1, -1)]  # B coefficients
        cols += [-h * s**k for k in range(n_poles - 1, -1, -1)]  # A coefficients (non-lead)
        m = np.column_stack(cols) / prev[:, None]
        rhs = h * s**n_poles / prev
        sw = np.sqrt(wt)[:, None]
        big = np.vstack(((m * sw).real, (m * sw).imag))
        rb = np.concatenate(((rhs * sw[:, 0]).real, (rhs * sw[:, 0]).imag))
        if not np.all(np.isfinite(big)):
            return theta
        try:
            theta, _ = lstsq_tall(big, rb)
        except np.linalg.LinAlgError:
            return None
        a = np.concatenate(([1.0], theta[n_zeros + 1 :]))
        prev = np.polyval(a, s)
        if not np.all(np.abs(prev) > 0):
            return theta
    return theta


def tf_model(fit: TfFit, Ts: float, structure: str, axis: str | None, n_samples: int = 0) -> Model:
    """The fitted transfer function as a sampled :class:`Model` (ZOH) for validation.

    Raises
    ------
    IdentError
        When the fit has no finite sampled form (a candidate whose coefficients ran off).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        b, f = c2d_zoh(fit.num, fit.den, fit.delay, Ts)
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(f))):
        raise IdentError(f"tf({fit.n_poles},{fit.n_zeros}): no finite sampled model")
    return Model(
        structure=structure, orders={"np": fit.n_poles, "nz": fit.n_zeros, "w0": fit.w0},
        Ts=float(Ts), a=[1.0], b=b, f=f, params=fit.theta, param_names=list(fit.names),
        covariance=fit.covariance, noise_variance=fit.cost, loss=fit.cost,
        n_samples=n_samples, axis=axis, continuous=fit.continuous,
    )  # fmt: skip


def tf_continuous_at(model: Model, theta: np.ndarray) -> ContinuousModel:
    """The continuous model of an ``fd``/``indirect`` model with parameters ``theta``."""
    o = model.orders
    num, den, delay = tf_from_theta(theta, int(o["np"]), int(o["nz"]), float(o["w0"]))
    # a delay at its bound 0 is differenced one-sided: the response is that at 0
    return ContinuousModel(num, den, max(delay, 0.0))


def fit_band(est: SpectralEstimate, band_hz: tuple[float, float] | None) -> SpectralEstimate:
    """``est`` with the weights outside ``band_hz`` set to zero."""
    if band_hz is None:
        return est
    lo, hi = band_hz
    wt = np.where((est.f >= lo) & (est.f <= hi), est.weight, 0.0)
    return SpectralEstimate(est.f, est.H, est.coherence, wt, est.method)


def first_stage(u: np.ndarray, r: np.ndarray, lags: int, lead: int = 5) -> np.ndarray:
    """The part of u that r explains: least squares of u on r(t + lead) … r(t − lags).

    A few leading lags take in what a zero-phase filter or a resampling of the record
    spread before its cause. What is left, u − û, holds the fed-back noise.
    """
    u = np.asarray(u, dtype=float)
    r = np.asarray(r, dtype=float)
    n = u.size
    shifts = range(-lead, lags + 1)
    cols = np.empty((n, len(shifts)), order="F")
    for j, k in enumerate(shifts):
        col = np.zeros(n)
        if k >= 0:
            col[k:] = r[: n - k]
        else:
            col[:k] = r[-k:]
        cols[:, j] = col
    cols = np.column_stack((cols, np.ones(n)))
    coef, _ = lstsq_tall(cols, u)
    return cols @ coef


def two_stage(
    u: np.ndarray, y: np.ndarray, r: np.ndarray, Ts: float, nb: int, nf: int, nk: int,
    axis: str | None = None, lags_s: float = 2.0,
) -> Model:  # fmt: skip
    """Two-stage method: an output-error model from the projection û of u on r to y.

    ``lags_s`` seconds of r make the first stage (long enough for the closed loop's
    response from r to u to die out).
    """
    from hexagcs.ident.pem import oe

    lags = int(min(round(lags_s / Ts), max(u.size // 20, 10)))
    u_hat = first_stage(u, r, lags)
    m = oe(u_hat, y, Ts, nb, nf, nk, axis=axis)
    m.structure = "twostage"
    return m


def unstable_poles(cont: ContinuousModel | None, tol: float = 1e-6) -> np.ndarray:
    """The right-half-plane poles (rad/s) of a continuous model (empty for none)."""
    if cont is None:
        return np.zeros(0, dtype=complex)
    p = np.roots(np.asarray(cont.den, dtype=float))
    return p[p.real > tol * max(1.0, float(np.max(np.abs(p))) if p.size else 1.0)]


def shared_unstable_poles(model_poles: np.ndarray, truth_poles: np.ndarray) -> list[bool]:
    """For each unstable model pole, whether the truth has one within 30 % of its size."""
    out = []
    for p in model_poles:
        near = [q for q in truth_poles if abs(q - p) <= 0.3 * max(abs(p), abs(q))]
        out.append(bool(near))
    return out


def describe_poles(poles: np.ndarray) -> str:
    """Poles as ``0.433±0.789j`` and ``1.2`` rad/s, for messages."""
    seen, parts = set(), []
    for p in sorted(poles, key=lambda z: (round(z.real, 6), -abs(z.imag))):
        key = (round(p.real, 6), round(abs(p.imag), 6))
        if key in seen:
            continue
        seen.add(key)
        parts.append(f"{p.real:.3g}±{abs(p.imag):.3g}j" if abs(p.imag) > 1e-9 else f"{p.real:.3g}")
    return ", ".join(parts) + " rad/s"


def window_fit(model: Model, u: np.ndarray, y: np.ndarray, window_s: float = 2.0,
               offsets: bool = False) -> float:  # fmt: skip
    """Simulation fit over consecutive windows of ``window_s``, each from its own initial
    state, pooled: 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) over all windows.

    For a model with an unstable pole a simulation over a long record diverges and its fit
    means nothing; over windows shorter than the pole's doubling time it measures how well
    the model describes the response, as for a stable model.
    """
    from hexagcs.ident.validate import predict

    n = y.size
    step = max(int(round(window_s / model.Ts)), 10)
    err = 0.0
    var = float(np.sum((y - np.mean(y)) ** 2))
    for a in range(0, n - step // 2, step):
        b = min(a + step, n)
        yhat = predict(model, u[a:b], y[a:b], k=None, initial="estimate", offsets=offsets)
        if not np.all(np.isfinite(yhat)):
            return -math.inf
        err += float(np.sum((y[a:b] - yhat) ** 2))
    if var <= 0:
        return -math.inf
    return 100.0 * (1.0 - math.sqrt(err / var))
