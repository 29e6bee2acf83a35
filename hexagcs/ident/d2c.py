"""Discrete to continuous conversion with a zero-order hold (MATLAB ``d2c(sys, 'zoh')``).

A ZOH-sampled strictly proper system always has at least one sample of delay, so
z^-nk in B with nk ≥ 1 is read as: one sample belongs to the hold and the remaining
nk − 1 samples are a pure input delay of (nk − 1)·Ts seconds (MATLAB stores it as
``InputDelay``). With nk = 0 the system has direct feed-through and no delay.

The inverse of the ZOH map is exact: for a state-space realisation (Φ, Γ, C, D) of the
discrete system, exp([[A, B], [0, 0]]·Ts) = [[Φ, Γ], [0, I]], so
[[A, B], [0, 0]] = logm([[Φ, Γ], [0, I]]) / Ts and C, D are unchanged.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import linalg, signal

from hexagcs.errors import UsageError
from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import expm_small
from hexagcs.ident.model import ContinuousModel, Model

# Coefficients this small relative to the largest are round-off of exact zeros.
_TRIM = 1e-10


#: Largest condition number of the eigenvectors for which the eigen-decomposition is
#: trusted to give the matrix logarithm (beyond it, near-repeated poles: scipy's logm).
EIG_COND_MAX = 1e6


def logm_small(m: np.ndarray) -> np.ndarray:
    """Principal matrix logarithm of a small diagonalisable matrix.

    V·diag(log λ)·V⁻¹ from the eigen-decomposition: for the few-state models of
    identification it agrees with ``scipy.linalg.logm`` to rounding and takes microseconds
    instead of milliseconds (the Schur–Padé iteration of logm dominated every d2c, and
    propagating a covariance through d2c calls it twice per parameter). A defective or
    nearly defective matrix (a repeated pole, an integrator beside the hold's unit
    eigenvalue) goes to logm, which handles it.
    """
    lam, vec = np.linalg.eig(m)
    if np.linalg.cond(vec) > EIG_COND_MAX:
        return linalg.logm(m)
    out = (vec * np.log(lam.astype(complex))) @ np.linalg.inv(vec)
    return out.real if np.max(np.abs(out.imag)) <= 1e-12 * max(1.0, np.max(np.abs(out))) else out


def _trim_leading(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    scale = np.max(np.abs(p)) if p.size else 0.0
    keep = np.flatnonzero(np.abs(p) > _TRIM * scale)
    return p[keep[0] :] if keep.size else np.zeros(1)


def d2c_tf(b: np.ndarray, a: np.ndarray, Ts: float) -> ContinuousModel:
    """Continuous equivalent of B(z⁻¹)/A(z⁻¹) under a zero-order hold.

    Parameters
    ----------
    b, a
        Numerator and denominator in powers of z⁻¹ (MATLAB convention, ``b`` with nk
        leading zeros, ``a[0] != 0``).
    Ts
        Sample time in seconds.

    Returns
    -------
    ContinuousModel
        ``num``/``den`` in descending powers of s (``den`` monic) and
        ``delay = (nk − 1)·Ts`` for nk ≥ 1, 0 for nk = 0.

    Raises
    ------
    IdentError
        If the system has a pole at z = 0 or on the negative real axis: no real
        continuous system samples to it (MATLAB refuses the same models).
    """
    b = np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    if a.size == 0 or a[0] == 0:
        raise IdentError("d2c: the denominator must start with a non-zero coefficient")
    nz = np.flatnonzero(b)
    if nz.size == 0:
        raise IdentError("d2c: the numerator is zero, the model has no response")
    nk = int(nz[0])
    extra = max(nk - 1, 0)
    b = b[extra:]  # keep the one sample of delay that the hold accounts for
    n = max(a.size, b.size)
    num = np.pad(b, (0, n - b.size)) / a[0]
    den = np.pad(a, (0, n - a.size)) / a[0]
    # trailing zeros of both (common factors z⁻¹) would otherwise appear as poles at z = 0
    while n > 1 and den[-1] == 0 and num[-1] == 0:
        num, den, n = num[:-1], den[:-1], n - 1
    if n == 1:
        return _continuous([num[0]], [1.0], extra * Ts)
    if den[-1] == 0:
        raise IdentError("d2c: the model has a pole at z = 0, which has no continuous equivalent")
    with warnings.catch_warnings():
        # a leading zero of the numerator is expected here, not a bad coefficient
        warnings.simplefilter("ignore", signal.BadCoefficients)
        phi, gam, c, d = signal.tf2ss(num, den)
    k = phi.shape[0]
    big = np.zeros((k + 1, k + 1))
    big[:k, :k] = phi
    big[:k, k:] = gam
    big[k, k] = 1.0
    log_big = logm_small(big)
    if np.iscomplexobj(log_big):
        if np.max(np.abs(log_big.imag)) > 1e-8 * max(1.0, np.max(np.abs(log_big.real))):
            raise IdentError(
                "d2c: a pole on the negative real axis of the z-plane has no real continuous "
                "equivalent"
            )
        log_big = log_big.real
    ac = log_big[:k, :k] / Ts
    bc = log_big[:k, k:] / Ts
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        numc, denc = signal.ss2tf(ac, bc, c, d)
    numc = _trim_leading(numc[0])
    return _continuous(numc / denc[0], denc / denc[0], extra * Ts)


def _continuous(num: np.ndarray, den: np.ndarray, delay: float) -> ContinuousModel:
    try:
        return ContinuousModel(num, den, delay)
    except UsageError as exc:  # e.g. an ill-conditioned logarithm that overflowed
        raise IdentError(f"d2c: {exc}") from exc


def d2c(model: Model) -> ContinuousModel:
    """Continuous ZOH equivalent of the input–output part G = B/(A·F) of ``model``."""
    return d2c_tf(model.b, model.g_den, model.Ts)


def _realise(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    """Controllable canonical realisation of a proper num/den (descending powers)."""
    num = _trim_leading(num)
    den = np.asarray(den, dtype=float)
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    if num.size > den.size:
        raise IdentError("the continuous model must be proper (deg num <= deg den)")
    num = np.pad(num, (den.size - num.size, 0))
    d = num[0]
    rest = num[1:] - d * den[1:]
    a = np.zeros((n, n))
    if n:
        a[0, :] = -den[1:]
        a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    if n:
        b[0, 0] = 1.0
    return a, b, rest.reshape(1, n), np.array([[d]])


def _ss2tf(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, den: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """SISO transfer function of (a, b, c, d), both in descending powers of z.

    den = det(zI − A) (or as given); the numerator is den·G truncated to degree n, from the
    Markov parameters h₀ = d, h_k = C·A^{k−1}·B: G = Σ h_k z⁻ᵏ, so num_k = Σ_j den_j·h_{k−j}.
    A few matrix–vector products instead of a second eigenvalue problem.
    """
    if den is None:
        den = np.real(np.poly(a))
    n = a.shape[0]
    h = np.empty(n + 1)
    h[0] = d
    v = b[:, 0]
    for i in range(1, n + 1):
        h[i] = c[0] @ v
        v = a @ v
    return np.convolve(den, h)[: n + 1], den


def c2d_zoh(
    num: np.ndarray, den: np.ndarray, delay: float, Ts: float, poles: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of num/den·exp(−delay·s), also for a fractional delay.

    Write delay = l·Ts + δ with 0 ≤ δ < Ts. Over one sample the delayed input equals
    u[k−l−1] during the first δ seconds and u[k−l] afterwards, which gives
    x[k+1] = Φx[k] + Γ(Ts−δ)u[k−l] + (Γ(Ts) − Γ(Ts−δ))u[k−l−1] with
    Γ(h) = ∫₀ʰ e^{Aσ}dσ·B (modified z-transform; Franklin, Powell & Workman).

    Parameters
    ----------
    poles
        The roots of ``den`` when the caller knows them (a process model's −1/Tp): the
        discrete denominator is then ∏(1 − e^{pTs}z⁻¹) without an eigenvalue problem.

    Returns
    -------
    b, f
        Numerator and denominator in powers of z⁻¹ (``b`` with the delay's leading zeros).
    """
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if delay < 0:
        raise IdentError(f"delay must be non-negative, got {delay:g} s")
    lag = int(np.floor(delay / Ts + 1e-9))
    frac = max(delay - lag * Ts, 0.0)
    if frac < 1e-9 * Ts:
        frac = 0.0
    ac, bc, cc, dc = _realise(num, den)
    k = ac.shape[0]
    if k == 0:  # a pure gain
        b = np.concatenate((np.zeros(lag), [float(dc[0, 0])]))
        if frac:
            b = np.concatenate((np.zeros(lag + 1), [float(dc[0, 0])]))
        return b, np.ones(1)

    def gamma(h: float) -> tuple[np.ndarray, np.ndarray]:
        big = np.zeros((k + 1, k + 1))
        big[:k, :k] = ac
        big[:k, k:] = bc
        e = expm_small(big * h)
        return e[:k, :k], e[:k, k:]

    phi, g_full = gamma(Ts)
    fz = None
    if poles is not None:
        fz = np.real(np.poly(np.exp(np.asarray(poles) * Ts)))
    if frac:
        _, g_late = gamma(Ts - frac)
        # augmented state [x; u[k-l-1]]; the feed-through sees the older input
        pa = np.zeros((k + 1, k + 1))
        pa[:k, :k] = phi
        pa[:k, k:] = g_full - g_late
        ga = np.vstack((g_late, [[1.0]]))
        ca = np.hstack((cc, dc))
        # the held input adds a pole at z = 0
        bz, fz = _ss2tf(pa, ga, ca, 0.0, None if fz is None else np.append(fz, 0.0))
    else:
        bz, fz = _ss2tf(phi, g_full, cc, float(dc[0, 0]), fz)
    # ss2tf gives equal-length arrays in descending powers of z; divided by zⁿ they are
    # already the coefficients in powers of z⁻¹
    return np.concatenate((np.zeros(lag), bz)), fz
