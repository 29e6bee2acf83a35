"""The exact small-signal model at hover, from the virtual controls to the measured rates.

This is the ground truth identification is scored against: the Jacobian of the model the
simulator integrates, written out by hand at level hover (all rotors at the trim speed,
no velocity, no wind), with everything between the controller's output and the gyro
reading the controller sees: the mixer (4.16) and PWM scaling, the propulsion delay, the
ESC map (3.37) and lag, the motors (3.33), the rigid body (3.34) with friction, blade
flapping and the gyro low-pass filter. Inputs ``(Up, Uq, Ur, Uw)`` in %, outputs the
filtered gyro ``(p, q, r)`` in rad/s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import control
import numpy as np

from sitl.flight.mixer import PWM_PER_UNIT
from sitl.flight.modes import rates_for
from sitl.model import airframe, thruster
from sitl.model.plant import HoverTrim, Plant, hover_trim

AXES = ("roll", "pitch", "yaw")
INPUTS = ("Up", "Uq", "Ur", "Uw")


@dataclass(frozen=True)
class HoverModel:
    """Linear model at hover.

    Attributes
    ----------
    ss : control.StateSpace
        From (Up, Uq, Ur, Uw) [%] to the filtered gyro (p, q, r) [rad/s], without delay.
    delay : float
        Input transport delay of the propulsion, s (as simulated: whole physics steps).
    trim : HoverTrim
        The equilibrium.
    state_names : tuple of str
    """

    ss: control.StateSpace
    delay: float
    trim: HoverTrim
    state_names: tuple[str, ...]

    def tf(self, axis: str) -> control.TransferFunction:
        """Minimal transfer function from the axis's virtual control to its rate, no delay."""
        i = AXES.index(axis)
        a, b, c = minimal_realization(self.ss.A, self.ss.B[:, i : i + 1], self.ss.C[i : i + 1, :])
        g = control.ss2tf(control.ss(a, b, c, 0.0))
        return _clean(g)

    def tf_with_pade(self, axis: str, order: int = 3) -> control.TransferFunction:
        """:meth:`tf` with the delay as a Padé approximation."""
        if self.delay <= 0:
            return self.tf(axis)
        num, den = control.pade(self.delay, order)
        return self.tf(axis) * control.tf(num, den)

    def frequency_response(self, axis: str, freq_hz: np.ndarray) -> np.ndarray:
        """Complex response at ``freq_hz`` including the exact delay e^(−jωT)."""
        w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
        g = self.tf(axis)
        resp = np.asarray(g(1j * w), dtype=complex).reshape(-1)
        return resp * np.exp(-1j * w * self.delay)


def _clean(g: control.TransferFunction, rtol: float = 1e-9) -> control.TransferFunction:
    """Drop round-off coefficients (relative to the largest) from a SISO transfer function."""
    num = np.atleast_1d(np.squeeze(g.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(g.den[0][0])).astype(float)
    num[np.abs(num) < rtol * np.max(np.abs(num))] = 0.0
    num = np.trim_zeros(num, "f")
    return control.tf(num if num.size else [0.0], den)


def _span(a: np.ndarray, start: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal basis of the Krylov space of ``start`` under ``a`` (staircase form)."""
    n = a.shape[0]
    scale = max(np.linalg.norm(start), 1e-300)
    u, sv, _ = np.linalg.svd(start, full_matrices=False)
    basis = u[:, sv > rtol * scale]
    new = basis
    while new.shape[1] and basis.shape[1] < n:
        v = a @ new
        v -= basis @ (basis.T @ v)
        vn = max(np.linalg.norm(a @ new), 1e-300)
        u, sv, _ = np.linalg.svd(v, full_matrices=False)
        new = u[:, sv > rtol * vn]
        basis = np.hstack([basis, new])
    return basis


def minimal_realization(a: np.ndarray, b: np.ndarray, c: np.ndarray, rtol: float = 1e-9):
    """Controllable and observable part of (A, B, C) by orthogonal projections.

    The identical rotors make most modes uncontrollable or unobservable from one axis;
    removing them on the state space is exact, while cancelling nearly equal poles and
    zeros of a polynomial is not. python-control's ``minreal`` needs slycot for this.
    """
    q = _span(a, b, rtol)
    a1, b1, c1 = q.T @ a @ q, q.T @ b, c @ q
    p = _span(a1.T, c1.T, rtol)
    return p.T @ a1 @ p, p.T @ b1, c1 @ p


def _indices(n: int, with_esc: bool) -> dict[str, int]:
    ix = {"rotor": 12}
    nxt = 12 + n
    if with_esc:
        ix["esc"] = nxt
        nxt += n
    ix["lpf"] = nxt
    ix["size"] = nxt + 3
    return ix


def hover_jacobians(plant: Plant, params: Mapping[str, float]):
    """A, B, C of the model at level hover; see the module docstring for the chain.

    Returns ``(A, B, C, trim, delay, names)``. State order: position (3), body velocity
    (3), angles (3), rates (3), rotor speeds (N), ESC voltages (N, only with a lag),
    gyro filter (3).
    """
    trim = hover_trim(plant)
    g = plant.geometry
    n = g.n
    with_esc = plant.esc_tau > 0
    ix = _indices(n, with_esc)
    nx = ix["size"]
    a = np.zeros((nx, nx))
    b = np.zeros((nx, 4))
    om0 = trim.omega
    t0 = plant.k_t * om0**2 * n  # total thrust = weight
    ixx, iyy, izz = np.diag(plant.inertia)
    m = plant.mass
    kf = plant.flap_k * t0

    a[0:3, 3:6] = np.eye(3)  # (3.34a) at ψ = 0
    a[3, 3] = a[4, 4] = -(plant.drag_t + kf) / m  # (3.29) and flapping (A.1)
    a[5, 5] = -plant.drag_t / m
    a[3, 7] = -plant.gravity  # (3.17) linearised
    a[4, 6] = plant.gravity
    a[6:9, 9:12] = np.eye(3)  # (3.34c) level
    a[9, 9] = -plant.drag_r / ixx  # (3.30)
    a[10, 10] = -plant.drag_r / iyy
    a[11, 11] = -plant.drag_r / izz
    a[9, 4] = -plant.flap_h * kf / ixx  # (A.2)
    a[10, 3] = plant.flap_h * kf / iyy
    w_g0 = -np.sum(g.spin) * om0  # (3.35e): zero for a balanced frame
    a[9, 10] += plant.ip * w_g0 / ixx  # (3.28)
    a[10, 9] -= plant.ip * w_g0 / iyy
    r0 = ix["rotor"]
    dthrust = 2 * plant.k_t * om0  # ∂T/∂Ω (3.22)
    dtorque = 2 * plant.k_q * om0  # ∂Q/∂Ω (3.23)
    for i in range(n):
        c = r0 + i
        a[5, c] = -dthrust / m
        a[9, c] = -g.y[i] * dthrust / ixx  # (3.19)
        a[10, c] = g.x[i] * dthrust / iyy  # (3.20)
        a[11, c] = -g.spin[i] * dtorque / izz  # (3.21)
        a[c, c] = -(plant.kt * plant.kv / plant.res + dtorque) / plant.ip  # (3.33)
    dv_du = thruster.esc_scale(plant.batt_v) * thruster.esc_curve_slope(trim.pwm) * PWM_PER_UNIT
    mixer = airframe.mixer_matrix(g)
    motor_gain = plant.kt / (plant.res * plant.ip)
    if with_esc:
        e0 = ix["esc"]
        for i in range(n):
            a[e0 + i, e0 + i] = -1.0 / plant.esc_tau
            a[r0 + i, e0 + i] = motor_gain
            b[e0 + i, :] = dv_du * mixer[i, :] / plant.esc_tau
    else:
        for i in range(n):
            b[r0 + i, :] = motor_gain * dv_du * mixer[i, :]
    wc = 2 * np.pi * params["INS_GYRO_FILTER"]
    l0 = ix["lpf"]
    for j in range(3):
        a[l0 + j, l0 + j] = -wc
        a[l0 + j, 9 + j] = wc
    c_out = np.zeros((3, nx))
    c_out[:, l0 : l0 + 3] = np.eye(3)
    _, _, dt = rates_for(params)
    delay = min(round(plant.esc_delay / dt), 127) * dt
    names = (
        ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
        + [f"omega{i + 1}" for i in range(n)]
        + ([f"vesc{i + 1}" for i in range(n)] if with_esc else [])
        + ["p_filt", "q_filt", "r_filt"]
    )
    return a, b, c_out, trim, delay, tuple(names)


def hover_model(params: Mapping[str, float]) -> HoverModel:
    """The exact small-signal model at hover for a parameter set."""
    plant = Plant.from_params(params)
    a, b, c, trim, delay, names = hover_jacobians(plant, params)
    return HoverModel(
        ss=control.ss(a, b, c, np.zeros((3, 4))), delay=delay, trim=trim, state_names=names
    )


def truth_summary(params: Mapping[str, float]) -> dict[str, dict]:
    """JSON-ready truth per axis: continuous num/den (descending powers of s), delay (s).

    Written into campaign manifests so the ground station can score models against it
    without re-deriving the vehicle.
    """
    model = hover_model(params)
    out: dict[str, dict] = {}
    for axis in AXES:
        g = model.tf(axis)
        out[axis] = {
            "num": [float(c) for c in np.atleast_1d(np.squeeze(g.num[0][0]))],
            "den": [float(c) for c in np.atleast_1d(np.squeeze(g.den[0][0]))],
            "delay": float(model.delay),
            "input": INPUTS[AXES.index(axis)],
            "output": f"{'pqr'[AXES.index(axis)]} (filtered gyro, rad/s)",
        }
    return out
