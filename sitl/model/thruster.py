"""The thruster chain of Figure 3.5: PWM → ESC voltage (3.37) → DC motor (3.33) → propeller.

Consistent propulsion
---------------------
With Table 3.1 and (3.37) as printed the vehicle cannot hover: (3.37) gives 0.36 V at
1000 µs and 4.79 V at 2000 µs, at most ≈ 9 N of thrust against 20.6 N of weight
(REFERENCE.md §2). hexagcs reads (3.37) as the ESC's output curve measured at a reference
supply of P(2000 µs) = 4.79 V and lets the ESC scale it to the battery it actually has:

    Vin = P(δ) · V_batt / P(2000)

With a full 3S LiPo (V_batt = 12.6 V, ``SIM_BATT_V``) full throttle puts the whole battery
on the motor, and the Table 3.1 motor and propeller hover at δ ≈ 1548 µs, 55 % of the PWM
range. Everything else in Table 3.1 is kept.
"""

from __future__ import annotations

import numpy as np

from sitl.params import Param, declare

PWM_MIN = 1000.0
PWM_MAX = 2000.0
# (3.37), δ in µs, Vin in V, without the stray trailing δ of the printed text.
ESC_POLY = (4.99e-9, -2.66e-5, 4.93e-2, -27.33)

PARAMS = declare(
    Param("SIM_PROP_CT", 0.01458, 1e-4, 0.1, "", "propeller thrust coefficient C_T (3.31)"),
    Param("SIM_PROP_CQ", 1.037e-3, 1e-5, 0.01, "", "propeller torque coefficient C_Q (3.32)"),
    Param("SIM_PROP_R", 0.14, 0.02, 0.5, "m", "propeller radius r_P (Table 3.1)"),
    Param("SIM_AIR_RHO", 1.20, 0.5, 1.5, "kg/m³", "air density ρ (Table 3.1)"),
    Param("SIM_MOT_KV", 4.19e-3, 1e-4, 0.1, "V·s/rad", "motor speed constant K_v (3.33a)"),
    Param("SIM_MOT_KT", 4.19e-3, 1e-4, 0.1, "N·m/A", "motor torque constant K_t (3.33b)"),
    Param("SIM_MOT_R", 1.0, 0.01, 10.0, "Ω", "motor resistance R (3.33a)"),
    Param("SIM_MOT_IP", 4.3e-5, 1e-7, 1e-2, "kg·m²", "motor and propeller inertia I_P,zz"),
    Param("SIM_BATT_V", 12.6, 5.0, 30.0, "V", "battery voltage the ESC scales (3.37) to"),
    Param("SIM_ESC_TAU", 0.0, 0.0, 0.2, "s", "ESC first-order lag time constant (0 = none)"),
    Param(
        "SIM_ESC_DELAY",
        0.005,
        0.0,
        0.1,
        "s",
        "propulsion transport delay, PWM to ESC (thesis §7.2); rounded to physics steps",
    ),
)


def prop_constants(ct: float, cq: float, rho: float, radius: float) -> tuple[float, float]:
    """k_T = C_T ρ π r⁴ and k_Q = C_Q ρ π r⁵ of (3.31)–(3.32), so T = k_T Ω², Q = k_Q Ω²."""
    return ct * rho * np.pi * radius**4, cq * rho * np.pi * radius**5


def esc_curve(pwm: np.ndarray | float) -> np.ndarray | float:
    """(3.37) as printed (without the stray δ): reference-supply voltage at PWM δ µs."""
    a3, a2, a1, a0 = ESC_POLY
    d = np.clip(pwm, PWM_MIN, PWM_MAX)
    return ((a3 * d + a2) * d + a1) * d + a0


def esc_curve_slope(pwm: float) -> float:
    """dP/dδ of (3.37), V/µs."""
    a3, a2, a1, _ = ESC_POLY
    return (3.0 * a3 * pwm + 2.0 * a2) * pwm + a1


def esc_scale(batt_v: float) -> float:
    """Factor from the (3.37) reference supply to the battery: V_batt / P(2000 µs)."""
    return batt_v / float(esc_curve(PWM_MAX))


def esc_voltage(pwm: np.ndarray | float, batt_v: float) -> np.ndarray | float:
    """Motor voltage commanded by PWM ``pwm`` on a ``batt_v`` battery (see module doc)."""
    return esc_curve(pwm) * esc_scale(batt_v)


def motor_current(v_in, omega, kv: float, res: float):
    """(3.33a): I = (Vin − K_v Ω)/R."""
    return (v_in - kv * omega) / res


def motor_acceleration(v_in, omega, kv: float, kt: float, res: float, ip: float, kq: float):
    """(3.33b)–(3.33c) as corrected in REFERENCE.md §2: dΩ/dt = (K_t I − k_Q Ω²)/I_P."""
    return (kt * motor_current(v_in, omega, kv, res) - kq * omega * omega) / ip
