"""Readable reference of the nonlinear model (3.34): matrices and vectors, one equation a line.

The fast kernel in :mod:`sitl.fast.kernel` writes the same model in the component form
(3.36a–l) with scalars; tests integrate both and compare. This module is the one to read.

State layout (float64 vector, SI units):
``[x, y, z, u, v, w, φ, θ, ψ, p, q, r, Ω_1 … Ω_N]`` — position in NED (m), body velocity
(m/s), Tait-Bryan angles (rad), body rates (rad/s), rotor speeds (rad/s, magnitude).
"""

from __future__ import annotations

import numpy as np

from sitl.model import aero, thruster
from sitl.model.plant import Plant

N_BODY = 12
IX_POS, IX_VEL, IX_ATT, IX_RATE, IX_ROTOR = 0, 3, 6, 9, 12


def rot_earth_to_body(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_L of (3.4): transforms earth-frame vectors into the body frame."""
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(psi), np.cos(psi)
    return np.array(
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
        ]
    )


def euler_rates_matrix(phi: float, theta: float) -> np.ndarray:
    """R_A⁻¹ of (3.8): η̇ = R_A⁻¹ ω (3.7)."""
    sf, cf = np.sin(phi), np.cos(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def rotor_forces(plant: Plant, omega_rotor: np.ndarray, rates: np.ndarray):
    """Thrust force, aerodynamic and gyroscopic torques of the rotors (3.22)–(3.28)."""
    g = plant.geometry
    thrust = plant.k_t * omega_rotor**2  # (3.22)
    drag_torque = plant.k_q * omega_rotor**2  # (3.23)
    force = np.array([0.0, 0.0, -thrust.sum()])  # (3.25)
    moment = np.array(
        [
            np.sum(-g.y * thrust),  # (3.19): M_p
            np.sum(g.x * thrust),  # (3.20): M_q
            np.sum(-g.spin * drag_torque),  # (3.21): reaction torques
        ]
    )
    w_g = -np.sum(g.spin * omega_rotor)  # (3.35e)
    p, q, _ = rates
    gyro = np.array([q * plant.ip * w_g, -p * plant.ip * w_g, 0.0])  # (3.28)
    return force, moment, gyro, thrust.sum()


def derivative(
    plant: Plant, state: np.ndarray, v_motor: np.ndarray, wind_ned: np.ndarray
) -> np.ndarray:
    """Time derivative of the state, (3.34a–d) with the motor model (3.33).

    Parameters
    ----------
    plant : Plant
        Constants of the vehicle.
    state : ndarray
        See the module docstring.
    v_motor : ndarray
        Motor voltages (N,), V.
    wind_ned : ndarray
        Wind velocity in NED, m/s.
    """
    vel = state[IX_VEL : IX_VEL + 3]
    phi, theta, psi = state[IX_ATT : IX_ATT + 3]
    rates = state[IX_RATE : IX_RATE + 3]
    omega_rotor = state[IX_ROTOR:]

    r_l = rot_earth_to_body(phi, theta, psi)
    v_air = vel - r_l @ wind_ned
    force_a, moment_a, moment_g, thrust = rotor_forces(plant, omega_rotor, rates)
    f_flap, m_flap = aero.flapping(v_air, thrust, plant.flap_k, plant.flap_h)
    force_g = r_l @ np.array([0.0, 0.0, plant.mass * plant.gravity])  # (3.17)
    force_r = aero.friction_force(v_air, plant.drag_t)  # (3.29)
    moment_r = aero.friction_moment(rates, plant.drag_r)  # (3.30)

    d = np.empty_like(state)
    d[IX_POS : IX_POS + 3] = r_l.T @ vel  # (3.34a)
    d[IX_VEL : IX_VEL + 3] = (
        -np.cross(rates, plant.mass * vel) + force_g + force_a + force_r + f_flap
    ) / plant.mass  # (3.34b)
    d[IX_ATT : IX_ATT + 3] = euler_rates_matrix(phi, theta) @ rates  # (3.34c)
    j = plant.inertia
    d[IX_RATE : IX_RATE + 3] = np.linalg.solve(
        j, -np.cross(rates, j @ rates) + moment_a + moment_g + moment_r + m_flap
    )  # (3.34d)
    d[IX_ROTOR:] = thruster.motor_acceleration(
        v_motor, omega_rotor, plant.kv, plant.kt, plant.res, plant.ip, plant.k_q
    )  # (3.33)
    # A motor cannot be driven backwards by its ESC: the speed stays ≥ 0.
    d[IX_ROTOR:] = np.where((omega_rotor <= 0.0) & (d[IX_ROTOR:] < 0.0), 0.0, d[IX_ROTOR:])
    return d


def specific_force(plant: Plant, state: np.ndarray, wind_ned: np.ndarray) -> np.ndarray:
    """What an ideal accelerometer measures in flight: non-gravitational force / mass."""
    vel = state[IX_VEL : IX_VEL + 3]
    phi, theta, psi = state[IX_ATT : IX_ATT + 3]
    rates = state[IX_RATE : IX_RATE + 3]
    v_air = vel - rot_earth_to_body(phi, theta, psi) @ wind_ned
    force_a, _, _, thrust = rotor_forces(plant, state[IX_ROTOR:], rates)
    f_flap, _ = aero.flapping(v_air, thrust, plant.flap_k, plant.flap_h)
    return (force_a + aero.friction_force(v_air, plant.drag_t) + f_flap) / plant.mass


def rk4_step(plant: Plant, state, v_motor, wind_ned, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step with inputs held (zero-order hold)."""
    k1 = derivative(plant, state, v_motor, wind_ned)
    k2 = derivative(plant, state + 0.5 * dt * k1, v_motor, wind_ned)
    k3 = derivative(plant, state + 0.5 * dt * k2, v_motor, wind_ned)
    k4 = derivative(plant, state + dt * k3, v_motor, wind_ned)
    out = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    out[IX_ROTOR:] = np.maximum(out[IX_ROTOR:], 0.0)
    return out
