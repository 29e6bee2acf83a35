"""The interface every autopilot's discrete rate controller offers to design and checks.

A rate controller is stepped once per control period with the rate target and the measured
rate (rad/s) and returns its output in the unit of the identified model's input (hexa-sitl:
virtual control in %, ArduPilot and PX4: normalised ±1). The design of chapter 6 assumes a
continuous PID on the error; :meth:`RateController.feedback_response` and
:meth:`RateController.reference_response` give the linear discrete controller (limits
inactive) so that the loop as flown can be analysed in the frequency domain, and
:func:`simulate_step` flies it, limits and all, against a plant.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from hexagcs.tune.plant import Plant


class RateController(ABC):
    """One axis's rate controller as an autopilot runs it, with its memory.

    Subclasses set ``rate_hz`` (the loop rate), ``out_max`` (the symmetric output limit,
    in the model's input unit) and ``autopilot`` (a short name).
    """

    autopilot: str = ""
    rate_hz: float
    out_max: float

    @property
    def ts(self) -> float:
        """The control period in seconds."""
        return 1.0 / self.rate_hz

    @abstractmethod
    def reset(self, target: float = 0.0, measurement: float = 0.0) -> None:
        """Forget integral, filters and derivative, as when the loop takes over at rest."""

    @abstractmethod
    def update(self, target: float, measurement: float) -> float:
        """Advance one control period; the output limited to ±``out_max``."""

    @abstractmethod
    def feedback_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """C_y(e^(jωTs)): output per unit of −measurement, limits inactive."""

    @abstractmethod
    def reference_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """C_r(e^(jωTs)): output per unit of target, limits inactive (u = C_r·r − C_y·y)."""

    @abstractmethod
    def params(self, axis: str) -> dict[str, float]:
        """The autopilot's parameters of one axis, in the autopilot's own units."""

    def refusals(self, axis: str) -> list[str]:
        """Why the autopilot would refuse or misfly these values; empty when none."""
        return [f"{n} = {v:g} (negative)" for n, v in self.params(axis).items() if v < 0]

    def design_plant(self, plant: Plant) -> Plant:
        """The plant a continuous PID on the error sees through this controller.

        Filters that act on the error before P, I and D alike belong to the loop, not to
        the PID; an autopilot with such a filter returns the plant with it in series so
        that the dominant poles are placed for the loop that flies.
        """
        return plant


def first_order_lowpass_alpha(cutoff_hz: float, ts: float) -> float:
    """ArduPilot's ``calc_lowpass_alpha_dt``: Ts/(Ts + 1/(2π fc)); 1 (no filter) for fc ≤ 0."""
    if cutoff_hz <= 0.0 or ts <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return min(max(ts / (ts + rc), 0.0), 1.0)


def z_inverse(omega: ArrayLike, ts: float) -> NDArray[np.complex128]:
    """z⁻¹ = e^(−jωTs) on the grid ``omega``."""
    return np.exp(-1j * np.asarray(omega, dtype=float) * ts)


def lowpass_response(alpha: float, zi: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """y[k] = y[k−1] + α(x[k] − y[k−1]) at z⁻¹ = ``zi``: α / (1 − (1 − α) z⁻¹)."""
    return alpha / (1.0 - (1.0 - alpha) * zi)


def zoh_response(omega: ArrayLike, ts: float) -> NDArray[np.complex128]:
    """The zero-order hold (1 − e^(−jωTs))/(jωTs): about half a sample of delay."""
    s = 1j * np.asarray(omega, dtype=float)
    return (1 - np.exp(-s * ts)) / (s * ts)


def flown_loop_response(
    plant: Plant, controller: RateController, omega: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """The loop as flown, C_y[e^(jωTs)] · ZOH(jω) · G(jω) with the exact delay.

    The sampled loop is represented by its fundamental (aliasing neglected, which holds
    while the plant rolls off below the Nyquist frequency π/Ts). Frequencies at or above
    π/Ts are dropped; returns the kept ω and the response there.
    """
    ts = controller.ts
    omega = np.asarray(omega, dtype=float)
    omega = omega[omega < 0.999 * math.pi / ts]
    resp = controller.feedback_response(omega) * zoh_response(omega, ts)
    return omega, resp * plant(1j * omega)


def discrete_plant(
    plant: Plant, h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, int]:
    """The plant ZOH-discretised at step ``h``: A, B, C, D of x⁺ = Ax + Bu, y = Cx + Du, and
    its delay in whole steps."""
    a, b, c, dm = scipy.signal.tf2ss(plant.num, plant.den)
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, dm), h, method="zoh")
    return ad, bd.ravel(), cd.ravel(), float(dd.ravel()[0]), round(plant.delay / h)


def simulate_step(
    plant: Plant,
    controller: RateController,
    step: float,
    duration: float,
    sim_rate_hz: float = 1200.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fly a target step of ``step`` rad/s from rest through ``controller`` against ``plant``.

    The plant is ZOH-discretised at the fine rate (a whole number of fine steps per control
    period, the nearest to ``sim_rate_hz``), its delay rounded to whole fine steps; the controller
    runs every control period on the output sampled there and holds its output. The target
    steps at t = 0, so a derivative or feed-forward kick is flown as it would be.

    Returns
    -------
    t, y, u : ndarray
        Fine time grid (s), plant output (rad/s) and plant input after the delay.
    """
    return simulate_target(plant, controller, lambda _k, _y: step, duration, sim_rate_hz)


def simulate_target(
    plant: Plant,
    controller: RateController,
    target: Callable[[int, float], float],
    duration: float,
    sim_rate_hz: float = 1200.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fly ``controller`` against ``plant`` from rest on a target that may depend on the rate.

    ``target(k, y)`` gives the rate target of control period k (from 0) given the rate
    measured there: a constant is :func:`simulate_step`; an autopilot's attitude loop
    around its rate loop (ArduCopter's ACRO) makes it a function of what was flown.
    Discretisation as in :func:`simulate_step`; one period at rest comes first.

    Between two controller updates every input the plant sees is known (the held command
    behind the delay), so each control period is advanced in one step of small matrix
    products instead of one per fine step; :func:`simulate_target_reference` is the same
    flight one fine step at a time. A period whose state leaves the finite numbers is
    flown again step by step, so a diverging flight ends where the reference's does.
    """
    ts = controller.ts
    sub = max(1, round(sim_rate_hz / controller.rate_hz))
    h = ts / sub
    ad, bd, cd, dd, nd = discrete_plant(plant, h)
    n = int(math.ceil(duration / ts)) * sub + 1
    period = _PeriodMatrices(ad, bd, cd, sub)
    line = [0.0] * nd  # commands on their way through the delay
    x = np.zeros(ad.shape[0])
    controller.reset(0.0, 0.0)
    controller.update(0.0, 0.0)  # one period at rest, as in simulate_target_reference
    u_in = 0.0
    t_out = np.arange(n) * h
    y_out, u_out = np.empty(n), np.empty(n)
    for k, i0 in enumerate(range(0, n, sub)):
        y = float(cd @ x) + dd * u_in
        u_cmd = controller.update(target(k, y), y)
        queued = line + [u_cmd] * sub
        u_seg, line = np.array(queued[:sub]), queued[sub:]
        ys = period.obs @ x + period.markov @ u_seg
        if dd:
            ys = ys + dd * np.concatenate(([u_in], u_seg[:-1]))
        x_next = period.a_sub @ x + period.ctrl @ u_seg
        m = min(sub, n - i0)
        if not np.all(np.isfinite(x_next)) or np.max(np.abs(x_next)) > 1e12:
            # step by step through this period to the first diverged state
            for j in range(m):
                y_out[i0 + j] = float(cd @ x) + dd * u_in
                u_in = float(u_seg[j])
                u_out[i0 + j] = u_in
                x = ad @ x + bd * u_in
                if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e12:
                    y_out[i0 + j :], u_out[i0 + j :] = np.nan, np.nan
                    return t_out, y_out, u_out
            continue
        y_out[i0 : i0 + m], u_out[i0 : i0 + m] = ys[:m], u_seg[:m]
        x, u_in = x_next, float(u_seg[-1])
    return t_out, y_out, u_out


class _PeriodMatrices:
    """One control period of ``sub`` fine ZOH steps as matrices: the outputs at its fine
    steps from the state at its start (``obs``) and from its inputs (``markov``, strictly
    lower triangular), and the state at its end (``a_sub``, ``ctrl``)."""

    def __init__(self, ad, bd, cd, sub: int) -> None:
        powers = [np.eye(ad.shape[0])]
        for _ in range(sub):
            powers.append(ad @ powers[-1])
        self.obs = np.array([cd @ p for p in powers[:sub]])
        impulse = [float(cd @ p @ bd) for p in powers[:sub]]  # cd·ad^j·bd
        self.markov = np.zeros((sub, sub))
        for j in range(1, sub):
            self.markov[j, :j] = impulse[j - 1 :: -1][:j]
        self.a_sub = powers[sub]
        self.ctrl = np.stack([powers[sub - 1 - j] @ bd for j in range(sub)], axis=1)


def simulate_target_reference(
    plant: Plant,
    controller: RateController,
    target: Callable[[int, float], float],
    duration: float,
    sim_rate_hz: float = 1200.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`simulate_target` one fine step at a time: the readable reference the fast
    version is tested against.

    Fly ``controller`` against ``plant`` from rest on a target that may depend on the rate.

    ``target(k, y)`` gives the rate target of control period k (from 0) given the rate
    measured there: a constant is :func:`simulate_step`; an autopilot's attitude loop
    around its rate loop (ArduCopter's ACRO) makes it a function of what was flown.
    Discretisation as in :func:`simulate_step`; one period at rest comes first.
    """
    ts = controller.ts
    sub = max(1, round(sim_rate_hz / controller.rate_hz))
    h = ts / sub
    ad, bd, cd, dd, nd = discrete_plant(plant, h)
    n = int(math.ceil(duration / ts)) * sub + 1
    line = deque([0.0] * nd)  # commands on their way through the delay
    x = np.zeros(ad.shape[0])
    controller.reset(0.0, 0.0)
    # One period at rest before the step: a controller whose first sample after a reset
    # only loads its filters (AC_PID) then sees the step as a step, as in flight.
    controller.update(0.0, 0.0)
    u_cmd = u_in = 0.0
    t_out = np.arange(n) * h
    y_out, u_out = np.empty(n), np.empty(n)
    for i in range(n):
        y = float(cd @ x) + dd * u_in
        if i % sub == 0:
            u_cmd = controller.update(target(i // sub, y), y)
        if nd:
            line.append(u_cmd)
            u_in = line.popleft()
        else:
            u_in = u_cmd
        y_out[i], u_out[i] = y, u_in
        x = ad @ x + bd * u_in
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e12:
            y_out[i:], u_out[i:] = np.nan, np.nan  # diverged: the rest is meaningless
            break
    return t_out, y_out, u_out


def replay(
    controller: RateController, target: ArrayLike, measurement: ArrayLike
) -> NDArray[np.float64]:
    """The controller's outputs for logged targets and measurements, one per sample.

    The samples must be the controller's own periods (a log at the loop rate); the state
    starts from the first sample as the autopilot's reset does.
    """
    r = np.asarray(target, dtype=float)
    y = np.asarray(measurement, dtype=float)
    if r.shape != y.shape or r.ndim != 1:
        raise ValueError("target and measurement must be 1-D arrays of one length")
    out = np.empty(r.size)
    if r.size == 0:
        return out
    controller.reset(float(r[0]), float(y[0]))
    for k in range(r.size):
        out[k] = controller.update(float(r[k]), float(y[k]))
    return out


def check_finite(values: Mapping[str, float]) -> None:
    """Refuse non-finite settings with the name that carries them."""
    for name, v in values.items():
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
