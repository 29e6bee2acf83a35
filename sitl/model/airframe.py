"""Airframe: mass, inertia and the rotor geometry for any rotor count.

The thesis's hexarotor (Figure 3.3, Table 3.1) numbers its rotors clockwise seen from
above, rotor 1 at 30° right of the nose, and alternates the spin so that the yaw signs of
(3.21)/(4.16) are −, +, −, +, −, + (REFERENCE.md §2). :func:`make_geometry` generates the
same pattern for N rotors so that quad and octa frames follow the same conventions.

Inertia
-------
Table 3.1 takes its inertia (3.8e-3, 3.8e-3, 7.1e-3 kg·m²) from another, smaller vehicle
[Sanca et al., 2010]; it does not fit the *measured* mass and arm length of the same table.
Six motor-and-propeller units of about 90 g at 0.32 m alone give I_xx ≈ 0.028 kg·m²; with
ESCs, arms and hub a point-mass estimate gives about 0.04, 0.04 and 0.075 kg·m², which
hexagcs uses. The choice matters: with Table 3.1's inertia the rate loops of Table 4.1 have
a phase margin of about −105° at the 60 Hz loop rate (the vehicle cannot fly), with the
consistent inertia about 35°. The Table 3.1 values remain one parameter change away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl.params import Param, declare

FRAME_ROTORS = {1: 4, 2: 6, 3: 8}  # FRAME_CLASS → rotor count, ArduPilot's numbering
FRAME_NAMES = {"quad": 1, "hexa": 2, "octa": 3}
# Parameter changes a frame needs besides FRAME_CLASS. Four Table 3.1 rotors must each
# carry a quarter of the weight, more than a 3S battery can spin them to: the quad flies
# on 4S, as such a quad would.
# THR_HOVER is the altitude loop's hover feed-forward for each.
FRAME_PRESETS: dict[int, dict[str, float]] = {
    1: {"SIM_BATT_V": 16.8, "THR_HOVER": 36.0},
    2: {},
    3: {"THR_HOVER": -35.7},
}

PARAMS = declare(
    Param(
        "FRAME_CLASS",
        2,
        1,
        3,
        "",
        "rotor count: 1 quad, 2 hexa, 3 octa",
        integer=True,
        values={1: "quad", 2: "hexa", 3: "octa"},
    ),
    Param(
        "FRAME_TYPE",
        1,
        0,
        1,
        "",
        "0 plus (rotor 1 on the nose), 1 X (rotor 1 half a spacing right of the nose)",
        integer=True,
        values={0: "plus", 1: "X"},
    ),
    Param("SIM_MASS", 2.1, 0.2, 20.0, "kg", "vehicle mass m (Table 3.1)"),
    Param("SIM_ARM_LEN", 0.32, 0.05, 2.0, "m", "arm length l, centre to rotor (Table 3.1)"),
    Param(
        "SIM_IXX",
        0.04,
        1e-4,
        1.0,
        "kg·m²",
        "moment of inertia about x_B (Table 3.1 gives 3.8e-3; see the module doc)",
    ),
    Param("SIM_IYY", 0.04, 1e-4, 1.0, "kg·m²", "moment of inertia about y_B (Table 3.1: 3.8e-3)"),
    Param("SIM_IZZ", 0.075, 1e-4, 2.0, "kg·m²", "moment of inertia about z_B (Table 3.1: 7.1e-3)"),
    Param("SIM_GRAVITY", 9.81, 9.7, 9.9, "m/s²", "acceleration of gravity g (Table 3.1)"),
)


@dataclass(frozen=True)
class Geometry:
    """Rotor positions in the body frame and spin directions.

    Attributes
    ----------
    x, y : ndarray
        Rotor positions along x_B (forward) and y_B (right), m.
    spin : ndarray
        +1 for a rotor turning clockwise seen from above (about +z_B, which points
        down), −1 for counter-clockwise. Its reaction torque on the body is −spin·Q.
    azimuth : ndarray
        Rotor azimuths, rad, clockwise from the nose.
    """

    x: np.ndarray
    y: np.ndarray
    spin: np.ndarray
    azimuth: np.ndarray

    @property
    def n(self) -> int:
        return len(self.x)


def make_geometry(n_rotors: int, arm_length: float, x_layout: bool = True) -> Geometry:
    """Rotor geometry for ``n_rotors`` equally spaced rotors (Figure 3.3 generalised).

    Rotor 1 sits half a spacing clockwise of the nose for the X layout (30° for the hexa,
    as in the thesis; 45° quad; 22.5° octa) or on the nose for the plus layout; the
    numbering continues clockwise and the spin alternates starting clockwise.
    """
    if n_rotors < 3 or n_rotors % 2:
        raise ValueError("rotor count must be even and at least 4")
    spacing = 2.0 * np.pi / n_rotors
    offset = spacing / 2.0 if x_layout else 0.0
    azimuth = offset + spacing * np.arange(n_rotors)
    spin = np.where(np.arange(n_rotors) % 2 == 0, 1.0, -1.0)
    return Geometry(
        x=arm_length * np.cos(azimuth),
        y=arm_length * np.sin(azimuth),
        spin=spin,
        azimuth=azimuth,
    )


def mixer_matrix(geom: Geometry) -> np.ndarray:
    """Rotor mix of (4.16) from the geometry, shape (N, 4) for (Up, Uq, Ur, Uw).

    (4.13)–(4.15): the pseudo-inverse of the moment map with α = lk_T set to 1, scaled by
    N/2 so that the rotor on an axis gets weight 1. Its columns are −sin(azimuth) for
    roll (a positive Up speeds up the left rotors: right side down), cos(azimuth) for
    pitch (front rotors up: nose up), −spin for yaw (speeds up the counter-clockwise
    rotors whose reaction torque turns the nose right) and 1 for throttle.
    """
    az = geom.azimuth
    cols = [-np.sin(az), np.cos(az), -geom.spin, np.ones_like(az)]
    mix = np.stack(cols, axis=1)
    mix[np.abs(mix) < 1e-12] = 0.0
    return mix


def inertia_matrix(ixx: float, iyy: float, izz: float) -> np.ndarray:
    """Diagonal inertia matrix J of the symmetric frame (§3.3.2)."""
    return np.diag([ixx, iyy, izz])
