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

from hexagcs.ident._linalg import lstsq_tall, vdot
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
        if gain_free:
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

    starts = sorted(
        (free.free(x) for x in _grid_starts(pt, Ts, duration)),
        key=lambda z: float(np.sum(cost(z) ** 2)),
    )
    best = None
    for z0 in starts[:N_STARTS]:
        res = optimize.least_squares(
            cost, z0, method="lm", x_scale="jac", ftol=1e-6, xtol=1e-6, max_nfev=40 * (z0.size + 1)
        )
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
