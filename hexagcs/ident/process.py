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
constants and the delay. Where the model's poles are distinct, the search evaluates the
model in its closed modal form (``modal_sensitivities``: the same ZOH samples without a
matrix exponential, the initial state as one geometric sequence per pole) and takes its
Jacobian analytically; elsewhere it discretises with ``c2d_zoh`` and differences.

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

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import lstsq_tall, scaled_gram_eig, vdot
from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.validate import free_responses

_TYPE = re.compile(r"^P([123])([DIZ]*)$")
# |ln Tp| bound of the search: 1e-9 s … 1e9 s, far outside anything a record resolves
_Z_BOUND = 20.0
# Evaluations of the residuals per search variable and start. MINPACK counts the
# evaluations a Jacobian costs only when it differences the residuals itself; with the
# Jacobian given, 15 per variable allow about as many iterations as 40 did then (a
# search that does not converge, such as an integrator the record does not have
# cancelled by a zero, ran 40 iterations before and runs about as many now).
_MAX_ITERATIONS = 15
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
        and the exact variable-projection Jacobian (Golub and Pereyra),
        −(I − P)·(∂A/∂x)·c − (A⁺)ᵀ·(∂A/∂x)ᵀ·r, with A the basis [simulated output, free
        responses], c its least-squares coefficients and r the residuals.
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
        norms, w, v = scaled_gram_eig(basis)
        if w.min() < _WELL_POSED * w.max():
            # columns nearly dependent (a zero cancelling the integrator): the least-squares
            # solution, and with it the derivative of the projection, is then ill-defined
            return None
        gram_inv = (v / w) @ v.T / np.outer(norms, norms)  # (AᵀA)⁻¹ from one eigenproblem
        coef = gram_inv @ (basis.T @ self.y)
        r = self.y - basis @ coef
        d_basis_c = coef[0] * d_sim + d_free.combined(coef[1:], n)  # (∂A/∂x_k)·c
        d_basis_r = np.vstack((r @ d_sim, d_free.correlated(r, n)))  # (∂A/∂x_k)ᵀ·r
        # −(I − P)·(∂A)c − (A⁺)ᵀ(∂A)ᵀr, with P = A(AᵀA)⁻¹Aᵀ and (A⁺)ᵀ = A(AᵀA)⁻¹; the second
        # term is small near a good fit but not on the way there
        return -d_basis_c + basis @ (gram_inv @ (basis.T @ d_basis_c - d_basis_r))


@dataclass
class _FreeSensitivity:
    """The plant's free responses in modal form and their derivatives.

    Column j is φⱼᵗ for the pole pⱼ (φⱼ = e^{pⱼTs}) and a constant for an integrator: the
    same space as the shifted impulse responses ``free_responses`` gives for distinct
    poles, in columns that stay far from parallel when the poles are slow (shifted impulse
    responses of a slow pole differ by a sample and are nearly the same column).
    """

    columns: np.ndarray  # N × order
    d_columns: np.ndarray | None  # N × poles: ∂(column j)/∂Tpⱼ; no other column moves
    n_par: int  # parameters (Tp…, Td, Tz)

    def responses(self, n: int) -> np.ndarray:
        return self.columns

    def correlated(self, r: np.ndarray, n: int) -> np.ndarray:
        """(∂ column j/∂x)ᵀ·r: rows j (columns of the basis), one column per parameter."""
        out = np.zeros((self.columns.shape[1], self.n_par))
        for j in range(self.d_columns.shape[1]):
            out[j, j] = r @ self.d_columns[:, j]
        return out

    def combined(self, c: np.ndarray, n: int) -> np.ndarray:
        """Σ_j c_j·∂(column j)/∂x: one column per parameter."""
        out = np.zeros((n, self.n_par), order="F")
        for j in range(self.d_columns.shape[1]):
            out[:, j] = c[j] * self.d_columns[:, j]
        return out


# Smallest eigenvalue of the basis's (unit-column) Gram matrix, relative to the largest,
# for which the analytic Jacobian is used: singular values 1e-5 apart.
_WELL_POSED = 1e-10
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
    # the integrator's pole at 0 counts: a time constant running off towards infinity
    # brings a pole onto it, and the two residues cancel
    every = np.append(p, [0.0] * ptype.integrator)
    if every.size > 1:
        gaps = np.abs(every[:, None] - every[None, :])[~np.eye(every.size, dtype=bool)]
        if np.min(gaps) < _POLE_SEPARATION * np.max(np.abs(every)):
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
    d_sim = np.zeros((n, n_par), order="F")  # written and read column by column
    modes = [(pi, ri) for pi, ri in zip(p, r, strict=True)]
    if ptype.integrator:
        modes.append((0.0, 1.0))
    for k, (pk, rk) in enumerate(modes):
        phi = np.exp(pk * Ts)
        b1, b2, db1, db2, db1_dd, db2_dd = _mode_input_weights(pk, Ts, delta)
        # every filter of this mode shares the denominator 1 − φz⁻¹: filter once (w) and
        # twice (w2), and take the numerators as shifts of those
        w = signal.lfilter([1.0], [1.0, -phi], u_lag)
        m = _taps(w, b1, b2, 1)
        sim += rk * m
        if not derivatives:
            continue
        if k < npl:  # a real pole: its place and its residue move with the parameters
            w2 = signal.lfilter([1.0], [1.0, -phi], w)
            # ∂m/∂p = (∂B)/F·u + Ts·φ·z⁻¹·B/F²·u
            dm_dp = _taps(w, db1, db2, 1) + Ts * phi * _taps(w2, b1, b2, 2)
            d_sim[:, k] += rk * dm_dp * dp_dtp[k]
            for j in range(npl):  # residue rₖ depends on every pole
                d_sim[:, j] += m * (dr_dp[k, j] * dp_dtp[j])
            if ptype.zero:
                d_sim[:, i_tz] += m * (pk * q[k])
        if ptype.delay:
            d_sim[:, i_td] += rk * _taps(w, db1_dd, db2_dd, 1)
    if direct:  # d = Tz/Tp (unit gain): G = d + r/(s − p)
        d = tz / tps[0]
        sim += d * u_lag
        if derivatives:
            d_sim[:, 0] += -tz / tps[0] ** 2 * u_lag
            d_sim[:, i_tz] += u_lag / tps[0]

    # free responses φⱼᵗ (and 1 for an integrator); ∂φⱼᵗ/∂pⱼ = t·Ts·φⱼᵗ
    t = np.arange(n, dtype=float)
    columns = np.empty((n, npl + ptype.integrator), order="F")
    for j in range(npl):
        columns[:, j] = np.exp((p[j] * Ts) * t)  # φⱼᵗ
    if ptype.integrator:
        columns[:, npl] = 1.0
    if not derivatives:
        return sim, None, _FreeSensitivity(columns, None, n_par)
    d_columns = np.empty((n, npl), order="F")
    for j in range(npl):
        d_columns[:, j] = (Ts * dp_dtp[j]) * t * columns[:, j]
    return sim, d_sim, _FreeSensitivity(columns, d_columns, n_par)


def _taps(w: np.ndarray, c1: float, c2: float, lag: int) -> np.ndarray:
    """c1·w[k − lag] + c2·w[k − lag − 1], zero before the record."""
    out = np.zeros(w.size)
    out[lag:] = c1 * w[: w.size - lag]
    out[lag + 1 :] += c2 * w[: w.size - lag - 1]
    return out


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
    max_delay: float | None = None, jacobian: str = "analytic",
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
    jacobian
        ``"analytic"`` (the modal form's, where it holds) or ``"differences"`` (forward
        differences of the residuals everywhere: the reference the speed is measured
        against).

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

    if jacobian not in ("analytic", "differences"):
        raise IdentError(f"jacobian must be 'analytic' or 'differences', got {jacobian!r}")

    def jac(z: np.ndarray) -> np.ndarray:
        j = prob.jacobian(free.params(z)) if jacobian == "analytic" else None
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
            max_nfev=_MAX_ITERATIONS * (z0.size + 1),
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
