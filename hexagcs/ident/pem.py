"""ARMAX, OE and BJ models by prediction-error minimisation.

All three are special cases of A(q)y = B(q)/F(q)·u + C(q)/D(q)·e, whose one-step
prediction error is ε = (D/C)·(A·y − (B/F)·u). The parameters minimise Σε² with
``scipy.optimize.least_squares`` (Levenberg–Marquardt) using the exact gradient, itself a
set of filtered and shifted signals:

* ∂ε/∂aᵢ = (D/C)·y(t−i)            * ∂ε/∂bᵢ = −(D/(C·F))·u(t−nk−i+1)
* ∂ε/∂fᵢ = (D/(C·F))·w(t−i), w = (B/F)·u
* ∂ε/∂cᵢ = −(1/C)·ε(t−i)            * ∂ε/∂dᵢ = (1/C)·v(t−i), v = A·y − w

The search starts from a linear estimate: Hannan–Rissanen (a long ARX model supplies
estimates of e) for ARMAX and the noise model, and instrumental variables for B/F, so it
starts close to the optimum and needs few iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from hexagcs.ident.arx import arx, check_orders, regressors
from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import orthonormal_basis, project_out, vdot
from hexagcs.ident.model import Model
from hexagcs.ident.validate import free_responses

# A relative loss decrease below this is far inside the noise of any parameter estimate.
_FTOL = 1e-7


@dataclass(frozen=True)
class _Layout:
    """Which polynomials are free and how many coefficients each has."""

    na: int = 0
    nb: int = 0
    nc: int = 0
    nd: int = 0
    nf: int = 0
    nk: int = 1

    @property
    def sizes(self) -> tuple[tuple[str, int], ...]:
        return (("a", self.na), ("b", self.nb), ("c", self.nc), ("d", self.nd), ("f", self.nf))

    @property
    def n0(self) -> int:
        return max(self.na, self.nk + self.nb - 1, self.nc, self.nd, self.nf, 0)

    def unpack(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        polys, i = {}, 0
        for name, n in self.sizes:
            part = theta[i : i + n]
            i += n
            polys[name] = (
                np.concatenate((np.zeros(self.nk), part))
                if name == "b"
                else (np.concatenate(([1.0], part)))
            )
        return polys

    def names(self) -> list[str]:
        return [f"{p}{i}" for p, n in self.sizes for i in range(1, n + 1)]


def stabilize(p: np.ndarray) -> np.ndarray:
    """Reflect roots outside the unit circle to 1/conj(r), keeping the polynomial monic.

    A predictor filters through 1/C and 1/F; they must be stable. The reflection keeps the
    magnitude response's shape, as MATLAB does for the noise model.
    """
    if p.size <= 1:
        return p
    r = np.roots(p)
    bad = np.abs(r) > 1.0
    if not bad.any():
        return p
    r[bad] = 1.0 / np.conj(r[bad])
    return np.real(np.poly(r)) * p[0]


def _shift(x: np.ndarray, k: int) -> np.ndarray:
    if k <= 0:
        return x
    out = np.zeros_like(x)
    out[k:] = x[:-k]
    return out


def _errors_and_jacobian(
    lay: _Layout, theta: np.ndarray, u: np.ndarray, y: np.ndarray, with_jac: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    p = lay.unpack(theta)
    a, b, d = p["a"], p["b"], p["d"]
    c, f = stabilize(p["c"]), stabilize(p["f"])
    w = signal.lfilter(b, f, u)
    v = signal.lfilter(a, [1.0], y) - w
    eps = signal.lfilter(d, c, v)
    # The data do not start at rest (detrending alone moves y(0)), so the unknown initial
    # states of B/F and D/C are estimated: the transients they can cause are projected out
    # of ε and, to first order, of its gradient (variable projection, Kaufman's form).
    n = y.size
    trans = [free_responses(d, c, n)]
    if lay.nf:
        g_free = free_responses(b, f, n)
        trans.append(np.column_stack([signal.lfilter(d, c, g) for g in g_free.T]))
    q = orthonormal_basis(np.column_stack(trans)[lay.n0 :])
    eps_full = eps
    eps = project_out(q, eps[lay.n0 :])
    if not with_jac:
        return eps, None
    cols = []
    if lay.na:
        yd = signal.lfilter(d, c, y)
        cols += [_shift(yd, i) for i in range(1, lay.na + 1)]
    if lay.nb or lay.nf:
        cf = np.convolve(c, f)
    if lay.nb:
        ud = signal.lfilter(d, cf, u)
        cols += [-_shift(ud, lay.nk + j) for j in range(lay.nb)]
    if lay.nc:
        ec = signal.lfilter([1.0], c, eps_full)
        cols += [-_shift(ec, i) for i in range(1, lay.nc + 1)]
    if lay.nd:
        vc = signal.lfilter([1.0], c, v)
        cols += [_shift(vc, i) for i in range(1, lay.nd + 1)]
    if lay.nf:
        wd = signal.lfilter(d, cf, w)
        cols += [_shift(wd, i) for i in range(1, lay.nf + 1)]
    return eps, project_out(q, np.column_stack(cols)[lay.n0 :])


def _lstsq(phi: np.ndarray, target: np.ndarray) -> np.ndarray:
    return np.linalg.lstsq(phi, target, rcond=None)[0]


def _innovations(u: np.ndarray, y: np.ndarray, n_long: int, nk: int) -> np.ndarray:
    """Estimate of e(t) from the residuals of a long ARX model (Hannan–Rissanen step 1)."""
    # lstsq rather than arx(): a long model of low-passed data is nearly rank deficient, and
    # here only its residuals matter, not its parameters
    phi, target, _ = regressors(y, u, n_long, n_long, nk)
    th = _lstsq(phi, target)
    a = np.concatenate(([1.0], th[:n_long]))
    b = np.concatenate((np.zeros(nk), th[n_long:]))
    return signal.lfilter(a, [1.0], y) - signal.lfilter(b, [1.0], u)


def _lagged(x: np.ndarray, lags: range, n0: int) -> list[np.ndarray]:
    n = x.size
    return [x[n0 - k : n - k] for k in lags]


def _arma_init(v: np.ndarray, nc: int, nd: int) -> tuple[np.ndarray, np.ndarray]:
    """C and D of D·v = C·e by Hannan–Rissanen (the noise part of BJ)."""
    n_long = max(nc + nd + 5, 10)
    ar = _lstsq(np.column_stack(_lagged(-v, range(1, n_long + 1), n_long)), v[n_long:])
    e = signal.lfilter(np.concatenate(([1.0], ar)), [1.0], v)
    n0 = max(nc, nd, n_long)
    cols = _lagged(-v, range(1, nd + 1), n0) + _lagged(e, range(1, nc + 1), n0)
    th = _lstsq(np.column_stack(cols), v[n0:] - e[n0:]) if cols else np.zeros(0)
    d = stabilize(np.concatenate(([1.0], th[:nd])))
    c = stabilize(np.concatenate(([1.0], th[nd:])))
    return c, d


def _iv_bf(
    u: np.ndarray, y: np.ndarray, nb: int, nf: int, nk: int
) -> tuple[np.ndarray, np.ndarray]:
    """B and F by instrumental variables, instruments from a first ARX model's simulation.

    Least squares on A·y = B·u is biased unless the noise is white in that form; the
    simulated output of the ARX model is correlated with the regressors but not with the
    noise, which removes the bias (IV, Söderström & Stoica).
    """
    first = arx(u, y, 1.0, nf, nb, nk)
    x = signal.lfilter(first.b, stabilize(first.a), u)
    phi, target, _ = regressors(y, u, nf, nb, nk)
    zeta, _, _ = regressors(x, u, nf, nb, nk)
    try:
        th = np.linalg.solve(zeta.T @ phi, zeta.T @ target)
    except np.linalg.LinAlgError:
        th = first.params
    f = stabilize(np.concatenate(([1.0], th[:nf])))
    return np.concatenate((np.zeros(nk), th[nf:])), f


def _initial(lay: _Layout, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    nk = lay.nk
    if lay.nf == 0:  # ARMAX: Hannan–Rissanen on A·y = B·u + C·e
        e = _innovations(u, y, max(lay.na + lay.nc + 5, 10), nk)
        n0 = max(lay.na, nk + lay.nb - 1, lay.nc, 1)
        phi = np.column_stack(
            _lagged(-y, range(1, lay.na + 1), n0)
            + _lagged(u, range(nk, nk + lay.nb), n0)
            + _lagged(e, range(1, lay.nc + 1), n0)
        )
        th = _lstsq(phi, y[n0:] - e[n0:])
        c = stabilize(np.concatenate(([1.0], th[lay.na + lay.nb :])))
        return np.concatenate((th[: lay.na + lay.nb], c[1:]))
    b, f = _iv_bf(u, y, lay.nb, lay.nf, nk)
    parts = [b[nk:]]
    if lay.nc or lay.nd:
        v = y - signal.lfilter(b, f, u)
        c, d = _arma_init(v, lay.nc, lay.nd)
        parts += [c[1:], d[1:]]
    parts.append(f[1:])
    return np.concatenate(parts)


def _pem(
    structure: str, orders: dict, lay: _Layout, u: np.ndarray, y: np.ndarray, Ts: float,
    axis: str | None, theta0: np.ndarray | None = None, max_nfev: int = 50,
) -> Model:  # fmt: skip
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    d = len(lay.names())
    if y.size - lay.n0 <= 2 * d:
        raise IdentError(f"too little data for {structure}: {y.size} samples")
    x0 = _initial(lay, u, y) if theta0 is None else np.asarray(theta0, dtype=float)
    res = optimize.least_squares(
        lambda th: _errors_and_jacobian(lay, th, u, y, False)[0],
        x0,
        jac=lambda th: _errors_and_jacobian(lay, th, u, y, True)[1],
        method="lm",
        x_scale="jac",
        ftol=_FTOL,
        max_nfev=max_nfev,
    )
    # Strongly low-passed noise drives a root of C towards z = −1, where the search crawls;
    # by then A, B (what the tuning needs) have long converged, so the search is capped and
    # the outcome recorded.
    polys = lay.unpack(res.x)
    # keep the stabilised filters the errors were computed with
    polys["c"], polys["f"] = stabilize(polys["c"]), stabilize(polys["f"])
    theta = np.concatenate(
        [polys["b"][lay.nk :] if name == "b" else polys[name][1:] for name, n in lay.sizes if n]
    )
    eps, jac = _errors_and_jacobian(lay, theta, u, y, True)
    m = eps.size
    sse = vdot(eps, eps)
    lam = sse / max(m - d, 1)
    cov = lam * np.linalg.pinv(jac.T @ jac)
    return Model(
        structure=structure, orders=orders, Ts=float(Ts), a=polys["a"], b=polys["b"],
        c=polys["c"], d=polys["d"], f=polys["f"], params=theta, param_names=lay.names(),
        covariance=cov, noise_variance=lam, loss=sse / m, n_samples=m, axis=axis,
        converged=bool(res.status > 0),
    )  # fmt: skip


def armax(
    u: np.ndarray, y: np.ndarray, Ts: float, na: int, nb: int, nc: int, nk: int = 1,
    *, axis: str | None = None,
) -> Model:  # fmt: skip
    """ARMAX(na, nb, nc, nk): A·y = B·u + C·e, MATLAB ``armax(data, [na nb nc nk])``.

    Returns
    -------
    Model
        Parameters ordered a, b, c; covariance λ(JᵀJ)⁻¹ with J = ∂ε/∂θ at the optimum.
    """
    check_orders(na=na, nb=nb, nc=nc, nk=nk)
    lay = _Layout(na=na, nb=nb, nc=nc, nk=nk)
    return _pem("armax", {"na": na, "nb": nb, "nc": nc, "nk": nk}, lay, u, y, Ts, axis)


def oe(
    u: np.ndarray, y: np.ndarray, Ts: float, nb: int, nf: int, nk: int = 1,
    *, axis: str | None = None,
) -> Model:  # fmt: skip
    """Output error OE(nb, nf, nk): y = (B/F)·u + e, MATLAB ``oe(data, [nb nf nk])``.

    The prediction error is the simulation error, so this fits the simulated output
    directly. Parameters ordered b, f.
    """
    check_orders(nb=nb, nf=nf, nk=nk)
    if nb < 1:
        raise IdentError("oe needs nb >= 1")
    lay = _Layout(nb=nb, nf=nf, nk=nk)
    return _pem("oe", {"nb": nb, "nf": nf, "nk": nk}, lay, u, y, Ts, axis)


def bj(
    u: np.ndarray, y: np.ndarray, Ts: float, nb: int, nc: int, nd: int, nf: int, nk: int = 1,
    *, axis: str | None = None,
) -> Model:  # fmt: skip
    """Box–Jenkins BJ(nb, nc, nd, nf, nk): y = (B/F)·u + (C/D)·e, MATLAB order.

    Parameters ordered b, c, d, f (as MATLAB lists them).
    """
    check_orders(nb=nb, nc=nc, nd=nd, nf=nf, nk=nk)
    if nb < 1:
        raise IdentError("bj needs nb >= 1")
    lay = _Layout(nb=nb, nc=nc, nd=nd, nf=nf, nk=nk)
    return _pem("bj", {"nb": nb, "nc": nc, "nd": nd, "nf": nf, "nk": nk}, lay, u, y, Ts, axis)
