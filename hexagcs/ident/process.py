"""Continuous process models fitted to sampled data (MATLAB ``procest``).

G(s) = K·(1 + Tz·s) / ((1 + Tp1·s)(1 + Tp2·s)(1 + Tp3·s)) · exp(−Td·s)

with 1–3 real poles, an optional zero, an optional delay and an optional integrator (an
extra factor 1/s), named by MATLAB's type strings: ``"P2"``, ``"P2D"``, ``"P1DZ"``,
``"P2DI"``, ``"P3DIZ"``… The section 5.3.7 model is a ``"P2"``. The integrating types suit
the rate dynamics of a multirotor: torque drives the angular acceleration, and the
aerodynamic damping of the rotation (a_R/I_xx in (3.34)) is so weak that the plant is an
integrator behind the motor lag for every frequency a flight record resolves.
The parameters minimise the simulation error of the exact ZOH discretisation (a fractional
delay included), so the fit is the one ``compare`` reports. K and the initial state enter
the simulated output linearly and are solved for by least squares inside every evaluation
(variable projection), which leaves a small, well-conditioned search over the time
constants and the delay.

A model with as many zeros as poles (``"P1Z"``) passes input steps straight through; with
a delay its samples jump when Td crosses a whole number of samples (the step then falls
just before or just after the sample instant), so Td of such a model is found on a
piecewise-smooth cost. Strictly proper models have a cost smooth in Td.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from itertools import combinations_with_replacement

import numpy as np
from scipy import optimize, signal

from hexagcs.ident._linalg import lstsq_tall, orthonormal_basis, project_out, vdot
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.validate import free_responses

_TYPE = re.compile(r"^P([123])([DIZ]*)$")
# |ln Tp| bound of the search: 1e-9 s … 1e9 s, far outside anything a record resolves
_Z_BOUND = 20.0
#: Best grid points refined by the local search (the cost has local minima in Td and Tz).
N_STARTS = 2


@dataclass(frozen=True)
class ProcessType:
    """A parsed MATLAB process-model type string."""

    poles: int
    zero: bool
    delay: bool
    integrator: bool = False

    @classmethod
    def parse(cls, text: str) -> ProcessType:
        m = _TYPE.match(text.strip().upper())
        if not m or len(set(m.group(2))) != len(m.group(2)):
            raise IdentError(
                f"unknown process model type {text!r}: use P1, P2 or P3, "
                "optionally followed by D (delay), I (integrator) and Z (zero), e.g. P2DI"
            )
        flags = m.group(2)
        return cls(int(m.group(1)), "Z" in flags, "D" in flags, "I" in flags)

    @property
    def name(self) -> str:
        # MATLAB's letter order: P2DIZ
        flags = ("D" if self.delay else "") + ("I" if self.integrator else "")
        return f"P{self.poles}{flags}{'Z' if self.zero else ''}"

    @property
    def param_names(self) -> list[str]:
        names = ["K"] + [f"Tp{i}" for i in range(1, self.poles + 1)]
        return names + (["Td"] if self.delay else []) + (["Tz"] if self.zero else [])


def process_tf(ptype: ProcessType, theta: np.ndarray) -> ContinuousModel:
    """The transfer function of parameters ``theta`` (ordered as ``param_names``).

    With an integrator K is the velocity gain, G(s) = K·…/(s·…), as in MATLAB's ``idproc``.
    """
    return ContinuousModel(*process_polynomials(ptype, theta))


def process_polynomials(
    ptype: ProcessType, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Numerator, monic denominator and delay of ``process_tf``, unchecked (the search's
    inner loop)."""
    k = theta[0]
    tps = theta[1 : 1 + ptype.poles]
    i = 1 + ptype.poles
    td = theta[i] if ptype.delay else 0.0
    tz = theta[i + ptype.delay] if ptype.zero else 0.0
    den = np.array([1.0, 0.0]) if ptype.integrator else np.ones(1)
    for tp in tps:
        den = np.convolve(den, [tp, 1.0])
    num = k * np.array([tz, 1.0]) if ptype.zero else np.array([k])
    return num / den[0], den / den[0], float(td)


class _Problem:
    """Simulation error as a function of the parameters, K and the initial state profiled."""

    def __init__(self, ptype: ProcessType, u: np.ndarray, y: np.ndarray, Ts: float):
        self.ptype, self.u, self.y, self.Ts = ptype, u, y, Ts

    def full(self, theta: np.ndarray, gain_free: bool) -> tuple[np.ndarray, float]:
        """Residuals and the gain; with ``gain_free`` K is solved for, else taken from θ."""
        th = np.array(theta, dtype=float)
        n = self.y.size
        if gain_free:
            # the closed modal form where it holds: the same samples without a matrix
            # exponential, about half the time of an evaluation
            modal = modal_sensitivities(self.ptype, th, self.u, self.Ts, derivatives=False)
            if modal is not None:
                sim, _, free_sens = modal
                basis = np.empty((n, self.ptype.poles + self.ptype.integrator + 1), order="F")
                basis[:, 0] = sim
                basis[:, 1:] = free_sens.responses(n)
                coef, r = lstsq_tall(basis, self.y)
                return r, float(coef[0])
            th = np.concatenate(([1.0], th))
        num, den, delay = process_polynomials(self.ptype, th)
        poles = -1.0 / th[1 : 1 + self.ptype.poles]
        if self.ptype.integrator:
            poles = np.append(poles, 0.0)
        b, f = c2d_zoh(num, den, delay, self.Ts, poles=poles)
        sim = signal.lfilter(b, f, self.u)
        # Transients of the plant's own states only (the input delay line starts empty):
        # their number does not change as Td crosses a whole sample, which keeps the cost
        # continuous in Td. With an integrator one of them is a constant output the record
        # may start from.
        f_plant = f[: poles.size + 1]  # f without the held input's pole at z = 0
        free = free_responses(np.ones(1), f_plant, self.y.size)
        # one column-major block rather than np.column_stack of the strided view: the
        # copy is a tenth of the time, and this runs thousands of times per fit
        basis = np.empty((self.y.size, free.shape[1] + gain_free), order="F")
        basis[:, gain_free:] = free
        if gain_free:
            basis[:, 0] = sim
        target = self.y if gain_free else self.y - sim
        coef, r = lstsq_tall(basis, target)
        return r, float(coef[0]) if gain_free else float(th[0])

    def jacobian(self, x: np.ndarray) -> np.ndarray | None:
        """∂r/∂x of the gain-free residuals at parameters ``x`` (Tp…, Td, Tz without K).

        Analytic, from the modal form of the discretised model (``modal_sensitivities``)
        and the variable-projection Jacobian in Kaufman's form, −(I − P)·(∂A/∂x)·c, with A
        the basis [simulated output, free responses] and c its least-squares coefficients.
        None where the modal form does not hold (poles that coincide, or a direct
        feed-through whose delay derivative is a jump): the caller then differences.
        """
        pt = self.ptype
        sens = modal_sensitivities(pt, x, self.u, self.Ts)
        if sens is None:
            return None
        sim, d_sim, d_free = sens
        n = self.y.size
        free = d_free.responses(n)
        basis = np.empty((n, free.shape[1] + 1), order="F")
        basis[:, 0] = sim
        basis[:, 1:] = free
        coef, _ = lstsq_tall(basis, self.y)
        q = orthonormal_basis(basis)
        d_basis_c = coef[0] * d_sim + d_free.combined(coef[1:], n)
        return -project_out(q, d_basis_c)


@dataclass
class _FreeSensitivity:
    """The free-response basis of the plant's poles and its derivatives, as long impulse
    responses (column j of the basis is g(t + j), its derivative dg(t + j))."""

    g: np.ndarray  # impulse response of 1/f_plant, n + order samples
    dg: np.ndarray | None  # (n + order) × parameters: ∂g/∂x

    def responses(self, n: int) -> np.ndarray:
        order = self.g.size - n
        return np.lib.stride_tricks.sliding_window_view(self.g[1:], n)[:order].T

    def combined(self, c: np.ndarray, n: int) -> np.ndarray:
        """Σ_j c_j·∂g(t + j)/∂x: one column per parameter."""
        out = np.zeros((n, self.dg.shape[1]))
        for j, cj in enumerate(c, start=1):
            out += cj * self.dg[j : j + n]
        return out


# Poles closer than this (relative) make the residues of the modal form cancel badly.
_POLE_SEPARATION = 1e-3


def modal_sensitivities(
    ptype: ProcessType, x: np.ndarray, u: np.ndarray, Ts: float, derivatives: bool = True
) -> tuple[np.ndarray, np.ndarray | None, _FreeSensitivity] | None:
    """Simulated output of the unit-gain model and its derivatives in the parameters.

    G(s) = (Σᵢ rᵢ/(s − pᵢ) + d)·e^{−s·Td} with pᵢ = −1/Tpᵢ (and p = 0 for an integrator,
    whose residue is the velocity gain, 1). Each mode, held between samples and delayed
    by Td = l·Ts + δ, is exactly xᵢ[k+1] = φᵢxᵢ[k] + β₁u[k−l] + β₂u[k−l−1] with
    φ = e^{pTs}, β₁ = γ(Ts − δ), β₂ = e^{p(Ts−δ)}·γ(δ), γ(h) = (e^{ph} − 1)/p: the same
    discretisation as ``c2d_zoh``, in closed form, so its derivatives in p, δ and the
    residues are closed-form too. For a mode m = B/F·u, ∂m = (∂B)/F·u − (∂F)/F·m.

    Returns
    -------
    (sim, d_sim, free) or None
        ``sim`` (N,), ``d_sim`` (N, parameters) in the order Tp…, Td, Tz, and the free
        responses of the plant's poles with their derivatives (without ``derivatives``:
        ``d_sim`` and ``free.dg`` are None); None when two poles are
        closer than ``_POLE_SEPARATION`` (relative) or the model feeds its input straight
        through with a delay (the cost then jumps in Td).
    """
    npl = ptype.poles
    tps = np.asarray(x[:npl], dtype=float)
    td = float(x[npl]) if ptype.delay else 0.0
    tz = float(x[npl + ptype.delay]) if ptype.zero else 0.0
    direct = ptype.zero and npl == 1 and not ptype.integrator
    if direct and ptype.delay:
        return None
    p = -1.0 / tps
    if npl > 1:
        gaps = np.abs(p[:, None] - p[None, :])[~np.eye(npl, dtype=bool)]
        if np.min(gaps) < _POLE_SEPARATION * np.max(np.abs(p)):
            return None
    n_par = npl + ptype.delay + ptype.zero
    i_td, i_tz = npl, npl + ptype.delay
    lag = int(np.floor(td / Ts + 1e-9))
    delta = max(td - lag * Ts, 0.0)
    if delta < 1e-9 * Ts:
        delta = 0.0
    u_lag = np.concatenate((np.zeros(lag), u[: u.size - lag])) if lag else u

    # residues of the unit-gain model: rᵢ = N(pᵢ)·qᵢ, qᵢ = 1/(∏Tp·pᵢ^I·∏_{j≠i}(pᵢ − pⱼ))
    lead = float(np.prod(tps))
    q = np.empty(npl)
    for i in range(npl):
        others = np.delete(p, i)
        q[i] = 1.0 / (lead * p[i] ** ptype.integrator * np.prod(p[i] - others))
    num_at = 1.0 + tz * p  # N(pᵢ), N(s) = 1 + Tz·s
    r = num_at * q
    # ∂rᵢ/∂pⱼ (∂ln qᵢ/∂pⱼ = 1/(pᵢ − pⱼ) + 1/pⱼ for j ≠ i; ∂ln(1/∏Tp)/∂pⱼ = 1/pⱼ)
    dr_dp = np.empty((npl, npl))
    for i in range(npl if derivatives else 0):
        for j in range(npl):
            if i == j:
                dlnq = 1.0 / p[i] - ptype.integrator / p[i]
                dlnq -= sum(1.0 / (p[i] - p[k]) for k in range(npl) if k != i)
                dr_dp[i, j] = num_at[i] * q[i] * dlnq + tz * q[i]
            else:
                dr_dp[i, j] = num_at[i] * q[i] * (1.0 / (p[i] - p[j]) + 1.0 / p[j])
    dp_dtp = 1.0 / tps**2

    n = u.size
    sim = np.zeros(n)
    d_sim = np.zeros((n, n_par))
    phis = np.exp(p * Ts)
    modes = [(pi, ri) for pi, ri in zip(p, r, strict=True)]
    if ptype.integrator:
        modes.append((0.0, 1.0))
    for k, (pk, rk) in enumerate(modes):
        phi = np.exp(pk * Ts)
        b1, b2, db1, db2, db1_dd, db2_dd = _mode_input_weights(pk, Ts, delta)
        m = signal.lfilter([0.0, b1, b2], [1.0, -phi], u_lag)
        sim += rk * m
        if not derivatives:
            continue
        if k < npl:  # a real pole: its place and its residue move with the parameters
            dm_dp = signal.lfilter([0.0, db1, db2], [1.0, -phi], u_lag)
            dm_dp += signal.lfilter([0.0, Ts * phi], [1.0, -phi], m)
            d_sim[:, k] += rk * dm_dp * dp_dtp[k]
            for j in range(npl):  # residue rₖ depends on every pole
                d_sim[:, j] += m * dr_dp[k, j] * dp_dtp[j]
            if ptype.zero:
                d_sim[:, i_tz] += m * pk * q[k]
        if ptype.delay:
            d_sim[:, i_td] += rk * signal.lfilter([0.0, db1_dd, db2_dd], [1.0, -phi], u_lag)
    if direct:  # d = Tz/Tp (unit gain): G = d + r/(s − p)
        d = tz / tps[0]
        sim += d * u_lag
        if derivatives:
            d_sim[:, 0] += -tz / tps[0] ** 2 * u_lag
            d_sim[:, i_tz] += u_lag / tps[0]

    # free responses: g is the impulse response of 1/f_plant, f_plant = ∏(1 − φⱼz⁻¹)
    # (·(1 − z⁻¹) with an integrator); ∂g/∂pⱼ = Ts·φⱼ·z⁻¹/(1 − φⱼz⁻¹)·g
    order = npl + ptype.integrator
    f_plant = np.real(np.poly(np.append(phis, [1.0] * ptype.integrator)))
    imp = np.zeros(n + order)
    imp[0] = 1.0
    g = signal.lfilter([1.0], f_plant, imp)
    if not derivatives:
        return sim, None, _FreeSensitivity(g, None)
    dg = np.zeros((n + order, n_par))
    for j in range(npl):
        dg[:, j] = signal.lfilter([0.0, Ts * phis[j]], [1.0, -phis[j]], g) * dp_dtp[j]
    return sim, d_sim, _FreeSensitivity(g, dg)


def _mode_input_weights(p: float, Ts: float, delta: float) -> tuple[float, ...]:
    """β₁, β₂ of one mode (see ``modal_sensitivities``), their p-derivatives and their
    δ-derivatives."""
    h1 = Ts - delta
    if p == 0.0:  # the integrator: γ(h) = h
        return h1, delta, 0.0, 0.0, -1.0, 1.0
    # expm1: a pole near the origin (a time constant far beyond the record) loses no digits
    e1 = np.exp(p * h1)
    b1 = np.expm1(p * h1) / p
    b2 = e1 * np.expm1(p * delta) / p  # = (e^{pTs} − e^{p(Ts−δ)})/p
    db1 = (h1 * e1 * p - np.expm1(p * h1)) / p**2
    ets = np.exp(p * Ts)
    db2 = ((Ts * ets - h1 * e1) * p - (ets - e1)) / p**2
    return b1, b2, db1, db2, -e1, e1


def _grid_starts(ptype: ProcessType, Ts: float, duration: float) -> list[np.ndarray]:
    # time constants log-spaced from two samples to a fifth of the record; fewer for three
    # poles, where the combinations multiply
    taus = np.geomspace(2.0 * Ts, max(duration / 5.0, 4.0 * Ts), 6 if ptype.poles < 3 else 5)
    # half-sample offsets keep the first steps of a direct feed-through model (P1DZ) away
    # from the whole-sample points where its cost jumps
    delays = [0.5 * Ts, 1.5 * Ts, 3.5 * Ts, 6.5 * Ts] if ptype.delay else [None]
    zeros = [0.0, taus[1], taus[3], -taus[1]] if ptype.zero else [None]
    starts = []
    for tps in combinations_with_replacement(taus[::-1], ptype.poles):
        for td in delays:
            for tz in zeros:
                x = list(tps) + ([td] if td is not None else []) + ([tz] if tz is not None else [])
                starts.append(np.array(x))
    return starts


class _Transform:
    """Map between the search variables z and the parameters (Tp…, Td, Tz) without K."""

    def __init__(self, ptype: ProcessType, td_max: float):
        self.np, self.delay, self.td_max = ptype.poles, ptype.delay, td_max

    def params(self, z: np.ndarray) -> np.ndarray:
        x = np.array(z, dtype=float)
        # bounded so that a pole the data cannot place (a time constant running off towards
        # infinity, K/(s·(1 + Tp·s)) → K/(Tp·s²)) stays computable
        x[: self.np] = np.exp(np.clip(z[: self.np], -_Z_BOUND, _Z_BOUND))
        if self.delay:
            x[self.np] = self.td_max * np.sin(z[self.np]) ** 2
        return x

    def free(self, x: np.ndarray) -> np.ndarray:
        z = np.array(x, dtype=float)
        z[: self.np] = np.log(x[: self.np])
        if self.delay:
            # never start exactly at Td = 0 or td_max, where sin² has zero slope
            frac = np.clip(x[self.np] / self.td_max, 0.01, 0.99)
            z[self.np] = np.arcsin(np.sqrt(frac))
        return z

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """dx/dz of ``params``, element by element (the map is diagonal)."""
        d = np.ones(z.size)
        inside = np.abs(z[: self.np]) < _Z_BOUND
        d[: self.np] = np.where(inside, np.exp(np.clip(z[: self.np], -_Z_BOUND, _Z_BOUND)), 0.0)
        if self.delay:
            d[self.np] = self.td_max * np.sin(2.0 * z[self.np])
        return d


def procest(
    u: np.ndarray, y: np.ndarray, Ts: float, ptype: str = "P2", *, axis: str | None = None,
    max_delay: float | None = None,
) -> Model:  # fmt: skip
    """Estimate a process model of type ``ptype`` (MATLAB ``procest(data, 'P2D')``).

    Parameters
    ----------
    u, y
        Input and output, detrended.
    Ts
        Sample time in seconds; the input is taken as held between samples (ZOH).
    ptype
        ``"P1"``–``"P3"`` with optional ``"D"`` (delay), ``"I"`` (integrator) and ``"Z"``
        (zero), in any order.
    max_delay
        Upper bound of Td in seconds (default: the smaller of 1 s and 1/10 of the record).

    Returns
    -------
    Model
        Structure ``"process"``; ``params`` are the continuous K, Tp1…, Td, Tz with their
        covariance λ(JᵀJ)⁻¹ (J the Jacobian of the simulation errors, the initial state
        profiled out); ``b``/``f`` the ZOH discretisation and ``continuous`` the model itself.
    """
    pt = ProcessType.parse(ptype)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.size
    if n < 10 * (pt.poles + 3):
        raise IdentError(f"too little data for process model {pt.name}: {n} samples")
    duration = n * Ts
    td_max = max_delay if max_delay is not None else min(1.0, duration / 10.0)
    prob = _Problem(pt, u, y, Ts)
    # The search runs unconstrained (MINPACK Levenberg–Marquardt) in variables that keep the
    # parameters feasible: Tp = exp(z) > 0, Td = td_max·sin²(z) ∈ [0, td_max], Tz free.
    free = _Transform(pt, td_max)

    def cost(z: np.ndarray) -> np.ndarray:
        return prob.full(free.params(z), gain_free=True)[0]

    def jac(z: np.ndarray) -> np.ndarray:
        j = prob.jacobian(free.params(z))
        if j is None:  # coinciding poles, or a delayed feed-through: difference instead
            # forward steps as least_squares takes them by default
            return optimize.approx_fprime(z, cost, 1.49e-8 * np.maximum(np.abs(z), 1.0))
        return j * free.derivative(z)

    starts = sorted(
        (free.free(x) for x in _grid_starts(pt, Ts, duration)),
        key=lambda z: float(np.sum(cost(z) ** 2)),
    )
    best = None
    for z0 in starts[:N_STARTS]:
        res = optimize.least_squares(
            cost, z0, jac=jac, method="lm", x_scale="jac", ftol=1e-6, xtol=1e-6,
            max_nfev=40 * (z0.size + 1),
        )  # fmt: skip
        if best is None or res.cost < best.cost:
            best = res
    best.x = free.params(best.x)
    converged = bool(best.status > 0)
    _, k = prob.full(best.x, gain_free=True)
    theta = np.concatenate(([k], best.x))
    # a pole pair may come out in either order; report the slow pole first, like MATLAB's
    # idproc display, so results of different runs compare
    tps = np.sort(theta[1 : 1 + pt.poles])[::-1]
    theta[1 : 1 + pt.poles] = tps
    r = prob.full(theta, gain_free=False)[0]
    jac = optimize.approx_fprime(theta, lambda th: prob.full(th, gain_free=False)[0], _steps(theta))
    sse = vdot(r, r)
    d = theta.size
    lam = sse / max(n - d, 1)
    cov = lam * np.linalg.pinv(jac.T @ jac)
    g = process_tf(pt, theta)
    b, f = c2d_zoh(g.num, g.den, g.delay, Ts)
    return Model(
        structure="process",
        orders={"type": pt.name, "poles": pt.poles, "zero": int(pt.zero), "delay": int(pt.delay),
                "integrator": int(pt.integrator)},
        Ts=float(Ts), a=[1.0], b=b, f=f, params=theta, param_names=pt.param_names,
        covariance=cov, noise_variance=lam, loss=sse / n, n_samples=n, axis=axis, continuous=g,
        converged=converged,
    )  # fmt: skip


def _steps(theta: np.ndarray) -> np.ndarray:
    # relative steps, with a floor for parameters at zero (a delay or zero time constant)
    return 1e-6 * np.maximum(np.abs(theta), 1e-3)
