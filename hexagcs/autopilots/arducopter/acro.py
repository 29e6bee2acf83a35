"""What ArduCopter's ACRO puts between the pilot's rate stick and the rate loop.

A verification step is flown with the sticks in ACRO, and ACRO does not hand the stick's
rate to the rate loop as it is. Each loop period (``SCHED_LOOP_RATE``), on one axis and for
small angles, as AC_AttitudeControl's ``input_rate_bf_roll_pitch_yaw`` does with the body
rate feed-forward on (``ATC_RATE_FF_ENAB`` 1, its default):

1. **Shaping.** The stick's rate ω_d is followed by a target rate ω_s: a first-order lag of
   time constant τ (``ACRO_RP_RATE_TC``, ``ACRO_Y_RATE_TC``; 0, none, by default), then a
   slew limit of ``ATC_ACCEL_x_MAX``: ω_s moves by at most a_max·Ts per period.
2. **Attitude correction.** An attitude target θ_t integrates ω_s; the rate target the
   rate loop is given (RATE.RDes) is ω_s plus the square-root controller of the attitude
   error, K·(θ_t − θ) with K = ``ATC_ANG_x_P`` near zero error (its acceleration limit is
   half of ``ATC_ACCEL_x_MAX``, within ArduPilot's bounds for the axis). θ is the
   vehicle's attitude as its EKF has it, from the gyro's unfiltered angle increments,
   while the rate the rate loop and the log see (RATE.R, the identified model's output)
   is the gyro behind its two-pole Butterworth low-pass ``INS_GYRO_FILTER``
   F(s) = 1/(1 + 2ζs/ω + s²/ω²), ζ = 1/√2: so θ = ∫y + (2ζ/ω)·y + ẏ/ω² (the integral of
   y/F), ahead of the integral of the logged rate by about 11 ms of it at 20 Hz.
3. The rate loop runs the next period on that target (ArduCopter's rate controller runs
   at the start of its fast loop, the mode after it).

So the rate lagging its target makes the target rise above the stick's rate: the attitude
correction pays back the angle lost while the rate rose, and the flown rate overshoots
more than the rate loop's own step does. With the feed-forward off the attitude target
takes the stick's rate unshaped and the rate loop gets the correction alone; with
``ACRO_OPTIONS`` bit 1 (rate loop only) the rate loop gets ω_s alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hexagcs.autopilots.base import AXIS_CODES
from hexagcs.tune.controllers.base import RateController, simulate_target
from hexagcs.tune.plant import Plant

DEG = math.pi / 180.0
CDEG = DEG / 100.0
#: ATC_ANG_x_P: ArduCopter's default angle-loop P (1/s).
ANGLE_P_DEFAULT = 4.5
#: ATC_ACCEL_x_MAX defaults (cdeg/s²).
ACCEL_DEFAULT_CDSS = {"roll": 110000.0, "pitch": 110000.0, "yaw": 27000.0}
#: Bounds of the attitude controller's acceleration limit (rad/s²): roll/pitch, yaw.
ANGLE_ACCEL_BOUNDS = {"rp": (40.0 * DEG, 720.0 * DEG), "yaw": (10.0 * DEG, 120.0 * DEG)}
#: ACRO_OPTIONS bit: the rate loop alone, no attitude correction.
ACRO_RATE_LOOP_ONLY = 1 << 1


@dataclass(frozen=True)
class AcroAxis:
    """ACRO's shaping and attitude correction on one axis (SI units).

    Attributes
    ----------
    rate_tc_s : float
        Time constant of the stick's rate lag (s), 0 for none.
    accel_max : float
        Slew limit of the target rate (rad/s²), 0 for none.
    angle_p : float
        Attitude-error gain (1/s).
    angle_accel : float
        Acceleration limit of the square-root attitude controller (rad/s²), 0: linear.
    feedforward : bool
        The shaped rate is fed forward (``ATC_RATE_FF_ENAB``).
    attitude_correction : bool
        The attitude error is corrected (not ``ACRO_OPTIONS`` rate loop only).
    gyro_filter_hz : float
        The gyro's low-pass cut-off (Hz, ``INS_GYRO_FILTER``), 0 for none.
    """

    rate_tc_s: float = 0.0
    accel_max: float = 0.0
    angle_p: float = ANGLE_P_DEFAULT
    angle_accel: float = 0.0
    feedforward: bool = True
    attitude_correction: bool = True
    gyro_filter_hz: float = 20.0


def acro_axis(params: Mapping[str, float], axis: str) -> AcroAxis:
    """ACRO's settings for ``axis`` from the vehicle's parameters (missing names:
    ArduCopter's defaults)."""
    code = AXIS_CODES[axis]
    tc_name = "ACRO_Y_RATE_TC" if axis == "yaw" else "ACRO_RP_RATE_TC"
    accel_name = f"ATC_ACCEL_{axis[0].upper()}_MAX"
    accel = max(float(params.get(accel_name, ACCEL_DEFAULT_CDSS[axis])), 0.0) * CDEG
    lo, hi = ANGLE_ACCEL_BOUNDS["yaw" if axis == "yaw" else "rp"]
    options = int(params.get("ACRO_OPTIONS", 0))
    return AcroAxis(
        rate_tc_s=max(float(params.get(tc_name, 0.0)), 0.0),
        accel_max=accel,
        angle_p=float(params.get(f"ATC_ANG_{code}_P", ANGLE_P_DEFAULT)),
        angle_accel=min(max(accel / 2.0, lo), hi) if accel > 0.0 else 0.0,
        feedforward=float(params.get("ATC_RATE_FF_ENAB", 1.0)) != 0.0,
        attitude_correction=not options & ACRO_RATE_LOOP_ONLY,
        gyro_filter_hz=max(float(params.get("INS_GYRO_FILTER", 20.0)), 0.0),
    )


def sqrt_controller(error: float, p: float, accel: float, dt: float) -> float:
    """The rate that takes an error away: P·error near zero, and beyond the distance
    accel/P² the rate that stops with deceleration ``accel`` (√(2·accel·(|e| − d/2)));
    never more than the error in one period ``dt``."""
    if accel <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * accel * abs(error)), error)
    else:
        linear = accel / (p * p)
        if abs(error) > linear:
            rate = math.copysign(math.sqrt(2.0 * accel * (abs(error) - linear / 2.0)), error)
        else:
            rate = error * p
    if dt > 0.0:
        rate = min(max(rate, -abs(error) / dt), abs(error) / dt)
    return rate


class AcroTarget:
    """ACRO's rate target for a stick rate, one loop period at a time.

    Called with the period's index and the rate measured there, it returns the target the
    rate loop runs on in that period (the one the mode set in the period before) and
    computes the next; :attr:`log` keeps each period's (stick, target) as RATE logs it.
    """

    def __init__(self, acro: AcroAxis, stick: NDArray[np.float64], ts: float) -> None:
        self.acro, self.stick, self.ts = acro, np.asarray(stick, dtype=float), float(ts)
        self.shaped = 0.0  # ω_s
        self.attitude_target = 0.0  # θ_t
        self.integral = 0.0  # ∫y
        self.last_rate = 0.0
        self.next_target = 0.0
        w = 2.0 * math.pi * acro.gyro_filter_hz
        # θ = ∫y + lead1·y + lead2·ẏ undoes the gyro filter's lag (module docstring)
        self.lead1 = math.sqrt(2.0) / w if w > 0.0 else 0.0
        self.lead2 = 1.0 / (w * w) if w > 0.0 else 0.0
        self.targets: list[float] = []

    def _shape(self, wanted: float) -> float:
        a, dt = self.acro, self.ts
        if a.rate_tc_s > 0.0:
            accel = sqrt_controller(wanted - self.shaped, 1.0 / max(a.rate_tc_s, 0.01), 0.0, dt)
            wanted = self.shaped + accel * dt
        if a.accel_max > 0.0:
            step = a.accel_max * dt
            wanted = min(max(wanted, self.shaped - step), self.shaped + step)
        return wanted

    def __call__(self, k: int, rate: float) -> float:
        a, dt = self.acro, self.ts
        flown = self.next_target
        self.integral += rate * dt
        attitude = self.integral + self.lead1 * rate + self.lead2 * (rate - self.last_rate) / dt
        self.last_rate = rate
        wanted = float(self.stick[min(k, self.stick.size - 1)])
        if a.feedforward or not a.attitude_correction:
            self.shaped = self._shape(wanted)
        if a.feedforward:
            target, advance = self.shaped, self.shaped
        else:
            target, advance = 0.0, wanted
        if a.attitude_correction:
            error = self.attitude_target - attitude
            target += sqrt_controller(error, a.angle_p, a.angle_accel, dt)
            self.attitude_target += advance * dt
        else:
            target = self.shaped
            self.attitude_target = attitude
        self.next_target = target
        self.targets.append(target)
        return flown


def acro_step(
    plant: Plant,
    controller: RateController,
    acro: AcroAxis,
    rate: float,
    step_s: float,
    before_s: float = 0.1,
    after_s: float = 0.5,
) -> dict[str, NDArray[np.float64]]:
    """A rate step of ``rate`` rad/s on the stick for ``step_s`` seconds, flown in ACRO by
    ``controller`` against ``plant`` from rest (``before_s`` of it first, ``after_s`` after
    the stick is back): the record at the loop rate as the verification reads it from the
    log, ``t``, ``y`` (the rate) and ``ref`` (the rate loop's target, RATE.RDes), with
    ``stick``."""
    ts = controller.ts
    n = int(round((before_s + step_s + after_s) / ts)) + 1
    t = np.arange(n) * ts
    stick = np.where((t >= before_s) & (t < before_s + step_s), rate, 0.0)
    shaper = AcroTarget(acro, stick, ts)
    t_fine, y_fine, _ = simulate_target(plant, controller, shaper, t[-1])
    y = np.interp(t, t_fine, y_fine)
    ref = np.asarray(shaper.targets[:n], dtype=float)
    if ref.size < n:
        ref = np.concatenate([ref, np.full(n - ref.size, ref[-1] if ref.size else 0.0)])
    return {"t": t, "y": y, "ref": ref, "stick": stick}
