"""Plant constants gathered from the parameters, and the hover trim."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from sitl.model import airframe, thruster
from sitl.model.airframe import Geometry


@dataclass(frozen=True)
class Plant:
    """Physical constants of one vehicle, SI units (Table 3.1 by default)."""

    geometry: Geometry
    mass: float
    inertia: np.ndarray
    gravity: float
    k_t: float
    k_q: float
    kv: float
    kt: float
    res: float
    ip: float
    batt_v: float
    esc_tau: float
    esc_delay: float
    drag_t: float
    drag_r: float
    flap_k: float
    flap_h: float

    @property
    def n_rotors(self) -> int:
        return self.geometry.n

    @classmethod
    def from_params(cls, p: Mapping[str, float]) -> Plant:
        n = airframe.FRAME_ROTORS[int(p["FRAME_CLASS"])]
        geom = airframe.make_geometry(n, p["SIM_ARM_LEN"], x_layout=bool(p["FRAME_TYPE"]))
        k_t, k_q = thruster.prop_constants(
            p["SIM_PROP_CT"], p["SIM_PROP_CQ"], p["SIM_AIR_RHO"], p["SIM_PROP_R"]
        )
        return cls(
            geometry=geom,
            mass=p["SIM_MASS"],
            inertia=airframe.inertia_matrix(p["SIM_IXX"], p["SIM_IYY"], p["SIM_IZZ"]),
            gravity=p["SIM_GRAVITY"],
            k_t=k_t,
            k_q=k_q,
            kv=p["SIM_MOT_KV"],
            kt=p["SIM_MOT_KT"],
            res=p["SIM_MOT_R"],
            ip=p["SIM_MOT_IP"],
            batt_v=p["SIM_BATT_V"],
            esc_tau=p["SIM_ESC_TAU"],
            esc_delay=p["SIM_ESC_DELAY"],
            drag_t=p["SIM_DRAG_T"],
            drag_r=p["SIM_DRAG_R"],
            flap_k=p["SIM_FLAP_K"],
            flap_h=p["SIM_FLAP_H"],
        )


@dataclass(frozen=True)
class HoverTrim:
    """Equilibrium of level hover: every rotor at the same speed, thrust = weight."""

    omega: float  # rotor speed, rad/s
    voltage: float  # motor voltage, V
    current: float  # motor current, A
    pwm: float  # µs
    throttle_pct: float  # PWM as a percentage of 1000–2000 µs
    u_w: float  # virtual throttle control Uw, % of [−100, 100]

    @property
    def feasible(self) -> bool:
        return thruster.PWM_MIN < self.pwm < thruster.PWM_MAX


def hover_trim(plant: Plant) -> HoverTrim:
    """Solve (3.22), (3.33) and the ESC map for level hover; raise if it cannot hover."""
    omega = np.sqrt(plant.mass * plant.gravity / (plant.n_rotors * plant.k_t))
    current = plant.k_q * omega**2 / plant.kt
    volts = plant.kv * omega + plant.res * current
    scale = thruster.esc_scale(plant.batt_v)
    lo = float(thruster.esc_curve(thruster.PWM_MIN)) * scale
    hi = float(thruster.esc_curve(thruster.PWM_MAX)) * scale
    if not lo < volts < hi:
        raise ValueError(
            f"cannot hover: needs {volts:.2f} V per motor, the ESC gives {lo:.2f}–{hi:.2f} V"
        )
    pwm = brentq(
        lambda d: float(thruster.esc_curve(d)) * scale - volts, thruster.PWM_MIN, thruster.PWM_MAX
    )
    return HoverTrim(
        omega=float(omega),
        voltage=float(volts),
        current=float(current),
        pwm=float(pwm),
        throttle_pct=(pwm - thruster.PWM_MIN) / 10.0,
        u_w=(pwm - 1500.0) / 5.0,
    )


def full_thrust_ratio(plant: Plant) -> float:
    """The rotors' thrust at full PWM over the vehicle's weight, every rotor alike.

    The motor's steady speed at the battery's voltage, V = K_v·Ω + R·k_Q·Ω²/K_t ((3.33)
    with the propeller's torque (3.32) as its load), against the hover's: thrust goes with
    Ω² (3.31). A vehicle tilted by θ holds its height only while this is at least 1/cos θ.
    """
    a = plant.res * plant.k_q / plant.kt
    full = plant.batt_v  # (3.37) at 2000 µs, scaled to the battery (thruster.esc_scale)
    omega = (-plant.kv + np.sqrt(plant.kv**2 + 4.0 * a * full)) / (2.0 * a)
    hover = np.sqrt(plant.mass * plant.gravity / (plant.n_rotors * plant.k_t))
    return float((omega / hover) ** 2)


#: The parameters :func:`hover_trim` depends on (through :meth:`Plant.from_params`).
HOVER_PARAMS = (
    "FRAME_CLASS",
    "SIM_MASS",
    "SIM_GRAVITY",
    "SIM_PROP_CT",
    "SIM_PROP_CQ",
    "SIM_PROP_R",
    "SIM_AIR_RHO",
    "SIM_MOT_KV",
    "SIM_MOT_KT",
    "SIM_MOT_R",
    "SIM_BATT_V",
)


def hover_failure(p: Mapping[str, float]) -> str | None:
    """Why a vehicle with parameters ``p`` cannot hover ("cannot hover: …"), or None."""
    try:
        hover_trim(Plant.from_params(p))
    except ValueError as exc:
        return str(exc)
    return None


def hover_reset(p: Mapping[str, float], defaults: Mapping[str, float]) -> dict[str, float]:
    """The physical parameters to put back so that ``p`` hovers again.

    Every :data:`HOVER_PARAMS` value but the frame that differs from its default (the
    frame's own preset, e.g. the quad's 4S battery, counting as its default).
    """
    frame = int(p["FRAME_CLASS"])
    wanted = {**defaults, **airframe.FRAME_PRESETS.get(frame, {})}
    return {
        name: float(wanted[name])
        for name in HOVER_PARAMS
        if name != "FRAME_CLASS" and p[name] != wanted[name]
    }
