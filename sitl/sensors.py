"""Sensors and attitude estimation (Table 2.1): gyro, accelerometer, barometer, heading.

Gyro and accelerometer are sampled at the physics rate with white noise and a constant
bias drawn once from the vehicle's seed, then low-pass filtered as the onboard software
does before the control loop. Roll and pitch come from a complementary filter of gyro and
accelerometer (with the acceleration a GPS velocity shows taken out, as ArduPilot's DCM
does; the simulated GPS is perfect), heading from gyro and a magnetometer-like heading, altitude and climb rate
from a barometer blended with the vertical acceleration. All noise comes from one seed;
``SIM_SENS_NOISE = 0`` turns every random term off for bit-for-bit repeatable runs.
Vibration on the IMU, the harmonic notch and ArduPilot's second-order gyro low-pass are
:mod:`sitl.imu`'s (all off by default).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sitl.params import Param, declare

PARAMS = declare(
    Param("SIM_SENS_NOISE", 1, 0, 1, "", "sensor noise and bias on (1) or off (0)", integer=True),
    Param("SIM_GYR_RND", 0.005, 0.0, 0.5, "rad/s", "gyro white noise, standard deviation"),
    Param(
        "SIM_GYR_BIAS",
        0.002,
        0.0,
        0.1,
        "rad/s",
        "gyro bias, standard deviation of the constant drawn per axis at start",
    ),
    Param("SIM_ACC_RND", 0.05, 0.0, 5.0, "m/s²", "accelerometer white noise, standard deviation"),
    Param("SIM_ACC_BIAS", 0.02, 0.0, 1.0, "m/s²", "accelerometer bias, standard deviation"),
    Param("SIM_BARO_RND", 0.05, 0.0, 5.0, "m", "barometric altitude noise, standard deviation"),
    Param("SIM_MAG_RND", 0.005, 0.0, 0.5, "rad", "heading measurement noise, standard deviation"),
    Param("INS_GYRO_FILTER", 20.0, 1.0, 200.0, "Hz", "gyro low-pass cut-off before the rate loop"),
    Param("INS_ACCEL_FILTER", 10.0, 1.0, 200.0, "Hz", "accelerometer low-pass cut-off"),
    Param(
        "AHRS_TAU",
        10.0,
        0.1,
        60.0,
        "s",
        "complementary filter time constant for roll and pitch (longer trusts the gyro more)",
    ),
    Param("AHRS_MAG_TAU", 5.0, 0.1, 120.0, "s", "complementary filter time constant for heading"),
    Param(
        "INAV_Z_OMEGA",
        2.0,
        0.1,
        20.0,
        "rad/s",
        "bandwidth of the baro/accelerometer altitude blend",
    ),
)

# Noise channels per physics step: gyro xyz, accel xyz, turbulence xyz.
N_FAST_NOISE = 9
# Noise channels per control tick: baro, heading, excitation.
N_TICK_NOISE = 3


def lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """Gain of the exact discretisation of 1/(s/ωc + 1): y += α(x − y)."""
    return 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)


@njit(cache=True)
def accel_tilt(fx: float, fy: float, fz: float) -> tuple[float, float]:
    """Roll and pitch of gravity as seen by an accelerometer at rest (f = −R_L g)."""
    roll = np.arctan2(-fy, -fz)
    pitch = np.arctan2(fx, np.sqrt(fy * fy + fz * fz))
    return roll, pitch


@njit(cache=True)
def wrap_pi(a: float) -> float:
    """Angle wrapped into [−π, π)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi
