"""Air friction (3.29)–(3.30), blade flapping (Appendix A) and wind."""

from __future__ import annotations

import numpy as np

from sitl.params import Param, declare

PARAMS = declare(
    Param("SIM_DRAG_T", 4.8e-2, 0.0, 2.0, "N·s/m", "translational air friction a_T (3.29)"),
    Param(
        "SIM_DRAG_R",
        6.4e-4,
        0.0,
        0.1,
        "N·m·s/rad",
        "rotational air friction a_R (3.30); Table 3.1 prints it as a second 'aT'",
    ),
    Param(
        "SIM_FLAP_K",
        0.003,
        0.0,
        0.2,
        "rad/(m/s)",
        "blade-flapping tilt of the thrust vector per m/s of horizontal airspeed (Appendix A, A.1)",
    ),
    Param(
        "SIM_FLAP_H",
        0.05,
        0.0,
        0.5,
        "m",
        "rotor plane height above the centre of gravity h_r (A.2)",
    ),
    Param("SIM_WIND_SPD", 0.0, 0.0, 20.0, "m/s", "steady wind speed"),
    Param(
        "SIM_WIND_DIR",
        0.0,
        0.0,
        360.0,
        "deg",
        "direction the wind blows from, clockwise from north",
    ),
    Param(
        "SIM_WIND_TURB",
        0.0,
        0.0,
        5.0,
        "m/s",
        "turbulence standard deviation per axis (first-order Gauss-Markov)",
    ),
    Param("SIM_WIND_TC", 2.0, 0.05, 60.0, "s", "turbulence correlation time"),
)


def friction_force(v_air_body: np.ndarray, a_t: float) -> np.ndarray:
    """(3.29): F_R = −A_T V, with V the velocity relative to the air."""
    return -a_t * v_air_body


def friction_moment(omega: np.ndarray, a_r: float) -> np.ndarray:
    """(3.30): M_R = −A_R ω."""
    return -a_r * omega


def flapping(v_air_body: np.ndarray, thrust: float, k_flap: float, h_r: float):
    """Blade-flapping force and restoring moment (A.1)–(A.2), small-angle form.

    The thrust vector tilts away from the horizontal airspeed by α = k·|v_h|, so the
    longitudinal force is sin(α)T ≈ k T v_h against the motion, applied at the rotor
    plane h_r above the centre of gravity. Returns (force, moment) in the body frame.
    """
    fx = -k_flap * thrust * v_air_body[0]
    fy = -k_flap * thrust * v_air_body[1]
    force = np.array([fx, fy, 0.0])
    # r × F with r = (0, 0, −h_r)
    moment = np.array([h_r * fy, -h_r * fx, 0.0])
    return force, moment


def steady_wind_ned(speed: float, from_deg: float) -> np.ndarray:
    """Wind velocity in NED for a wind blowing *from* ``from_deg`` (meteorological)."""
    d = np.radians(from_deg)
    return np.array([-speed * np.cos(d), -speed * np.sin(d), 0.0])
