"""ArduPilot's AC_PID as ArduCopter's rate loops fly it (``ATC_RAT_RLL/PIT/YAW_*``).

Once per loop period Ts = 1/``SCHED_LOOP_RATE`` (400 Hz by default), with the target
and the measured rate in rad/s and first-order low-pass filters
y ← y + α(x − y), α = Ts/(Ts + 1/(2π·f)) (α = 1, no filter, for f = 0):

    target   rT ← low-pass FLTT of the target
    error    eF ← low-pass FLTE of (rT − measurement)
    deriv.   dF ← low-pass FLTD of (eF[k] − eF[k−1])/Ts        (D on the filtered error)
    integral I  ← clamp(I + KI·eF·Ts, ±IMAX), only shrinking while the mixer saturates
    output   u  = KP·eF + I + KD·dF + FF·rT                    (normalised, ±1 at the mixer)

so, linearly, u = PID(z)·LE(z)·(LT(z)·r − y) + FF·LT(z)·r with PID(z) = KP + KI·Ts/(1 − z⁻¹)
+ KD·LD(z)·(1 − z⁻¹)/Ts. The design's continuous gains map 1:1 (P in 1/(rad/s), I in
1/rad, D in s/rad) since ArduPilot's P, I and D are the parallel gains on the error in
rad/s. The slew limiter (SMAX), the PD limit (PDMX), D_FF and the notches are assumed off
(their defaults). The identified model for ArduPilot goes from the normalised rate
controller output (RATE.ROut, POut, YOut) to the body rate in rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.autopilots.base import FAST_OMEGA_GRID, LoopModel
from hexagcs.tune.controllers.base import (
    RateController,
    check_finite,
    first_order_lowpass_alpha,
    lowpass_response,
    z_inverse,
)
from hexagcs.tune.gains import axis_code, axis_name
from hexagcs.tune.plant import Plant
from hexagcs.tune.shaping import AccelLimit, acceleration_limit

LOOP_RATE_HZ = 400.0  # SCHED_LOOP_RATE of ArduCopter's SITL and most flight controllers
OUT_MAX = 1.0

# Parameter suffix → field of ACPIDGains.
SUFFIXES = {
    "P": "p",
    "I": "i",
    "D": "d",
    "FF": "ff",
    "IMAX": "imax",
    "FLTT": "fltt_hz",
    "FLTE": "flte_hz",
    "FLTD": "fltd_hz",
}

# Parameters that the model assumes at their default (off); a vehicle with them set flies
# a controller the model does not describe.
ASSUMED_OFF = ("SMAX", "PDMX", "D_FF", "NTF", "NEF")


@dataclass(frozen=True)
class ACPIDGains:
    """One axis's AC_PID parameters in ArduPilot's units (filters in Hz, 0 = off)."""

    p: float
    i: float
    d: float
    ff: float = 0.0
    imax: float = 0.5
    fltt_hz: float = 20.0
    flte_hz: float = 0.0
    fltd_hz: float = 20.0

    def __post_init__(self) -> None:
        check_finite(asdict(self))

    def params(self, axis: str) -> dict[str, float]:
        """``ATC_RAT_X_P`` … ``ATC_RAT_X_FLTD`` for one axis."""
        x = axis_code(axis)
        return {f"ATC_RAT_{x}_{sfx}": float(getattr(self, f)) for sfx, f in SUFFIXES.items()}


# ArduCopter 4.x firmware defaults: roll and pitch alike; yaw filters its error at 2.5 Hz
# (ArduPilot's SITL defaults files raise yaw to P 0.3, I 0.02).
DEFAULT_GAINS = {
    "roll": ACPIDGains(0.135, 0.135, 0.0036, 0.0, 0.5, 20.0, 0.0, 20.0),
    "pitch": ACPIDGains(0.135, 0.135, 0.0036, 0.0, 0.5, 20.0, 0.0, 20.0),
    "yaw": ACPIDGains(0.18, 0.018, 0.0, 0.0, 0.5, 20.0, 2.5, 20.0),
}


#: ArduCopter's documented ranges of the rate gains (AC_AttitudeControl_Multi's
#: parameter table), per axis: P, I, D.
DOCUMENTED_RANGES = {
    "roll": {"P": (0.01, 0.5), "I": (0.01, 2.0), "D": (0.0, 0.05)},
    "pitch": {"P": (0.01, 0.5), "I": (0.01, 2.0), "D": (0.0, 0.05)},
    "yaw": {"P": (0.1, 2.5), "I": (0.01, 1.0), "D": (0.0, 0.02)},
}


def gains_from_params(params: Mapping[str, float], axis: str) -> ACPIDGains:
    """One axis's AC_PID gains from a parameter set (missing names: ArduCopter's defaults)."""
    x = axis_code(axis)
    base = DEFAULT_GAINS[axis_name(axis)]
    values = {
        f: float(params[f"ATC_RAT_{x}_{sfx}"])
        for sfx, f in SUFFIXES.items()
        if f"ATC_RAT_{x}_{sfx}" in params
    }
    return replace(base, **values)


def unmodelled(params: Mapping[str, float], axis: str) -> list[str]:
    """Parameters set on the vehicle that this model of AC_PID leaves out."""
    x = axis_code(axis)
    return [
        f"ATC_RAT_{x}_{sfx} = {params[f'ATC_RAT_{x}_{sfx}']:g}"
        for sfx in ASSUMED_OFF
        if params.get(f"ATC_RAT_{x}_{sfx}", 0.0) != 0.0
    ]


class ACPID(RateController):
    """AC_PID ``update_all`` + ``update_i`` + feed-forward, with the mixer's limit flag.

    The mixer's saturation (the ``limit`` argument ArduCopter passes from
    ``motors.limit.roll`` etc.) is modelled as the previous output having reached
    ±``out_max``.
    """

    autopilot = "arducopter"

    def __init__(
        self, gains: ACPIDGains, *, rate_hz: float = LOOP_RATE_HZ, out_max: float = OUT_MAX
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"loop rate must be > 0 Hz, got {rate_hz}")
        self.gains = gains
        self.rate_hz, self.out_max = float(rate_hz), float(out_max)
        ts = self.ts
        self._at = first_order_lowpass_alpha(gains.fltt_hz, ts)
        self._ae = first_order_lowpass_alpha(gains.flte_hz, ts)
        self._ad = first_order_lowpass_alpha(gains.fltd_hz, ts)
        self.reset()

    def reset(self, target: float = 0.0, measurement: float = 0.0) -> None:
        self._target = target
        self._error = target - measurement
        self._derivative = 0.0
        self._integrator = 0.0
        self._limit = False
        self._fresh = True

    def load_state(self, target: float, error: float, derivative: float, integrator: float) -> None:
        """Continue from a logged state (PIDR's Tar, Err, D/KD and I): the filtered target,
        the filtered error, the filtered derivative and the integrator."""
        self._target, self._error = float(target), float(error)
        self._derivative, self._integrator = float(derivative), float(integrator)
        self._fresh = False

    def update(
        self,
        target: float,
        measurement: float,
        limit: bool | None = None,
        dt: float | None = None,
    ) -> float:
        """One loop period; ``limit`` is the mixer's saturation flag for this sample
        (ArduCopter's ``motors.limit``), by default whether the last output reached
        ±``out_max``; ``dt`` the period this sample took (ArduCopter passes the measured
        loop time; default 1/``rate_hz``)."""
        g = self.gains
        if dt is None:
            ts, at, ae, ad = self.ts, self._at, self._ae, self._ad
        else:
            ts = float(dt)
            at = first_order_lowpass_alpha(g.fltt_hz, ts)
            ae = first_order_lowpass_alpha(g.flte_hz, ts)
            ad = first_order_lowpass_alpha(g.fltd_hz, ts)
        if limit is not None:
            self._limit = bool(limit)
        if self._fresh:  # AC_PID's first sample after a reset only loads its filters
            self._fresh = False
            self._target = target
            self._error = target - measurement
            self._derivative = 0.0
        else:
            error_last = self._error
            self._target += at * (target - self._target)
            self._error += ae * ((self._target - measurement) - self._error)
            self._derivative += ad * ((self._error - error_last) / ts - self._derivative)
        if g.i != 0.0:
            shrinking = (self._integrator > 0 > self._error) or (self._integrator < 0 < self._error)
            if not self._limit or shrinking:
                self._integrator += self._error * g.i * ts
                self._integrator = min(max(self._integrator, -g.imax), g.imax)
        else:
            self._integrator = 0.0
        u = g.p * self._error + self._integrator + g.d * self._derivative + g.ff * self._target
        self._limit = abs(u) >= self.out_max
        return min(max(u, -self.out_max), self.out_max)

    def terms(self) -> dict[str, float]:
        """The last sample's P, I, D and FF terms (as ArduPilot logs them in PIDR/P/Y)."""
        g = self.gains
        return {
            "P": g.p * self._error,
            "I": self._integrator,
            "D": g.d * self._derivative,
            "FF": g.ff * self._target,
        }

    def _pid(self, zi: NDArray[np.complex128]) -> NDArray[np.complex128]:
        g, ts = self.gains, self.ts
        deriv = lowpass_response(self._ad, zi) * (1 - zi) / ts
        return g.p + g.i * ts / (1 - zi) + g.d * deriv

    def feedback_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        zi = z_inverse(omega, self.ts)
        return self._pid(zi) * lowpass_response(self._ae, zi)

    def reference_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        zi = z_inverse(omega, self.ts)
        lt = lowpass_response(self._at, zi)
        return (self._pid(zi) * lowpass_response(self._ae, zi) + self.gains.ff) * lt

    def params(self, axis: str) -> dict[str, float]:
        return self.gains.params(axis)

    def refusals(self, axis: str) -> list[str]:
        out = super().refusals(axis)
        if self.gains.imax > self.out_max:
            out.append(f"IMAX {self.gains.imax:g} above the output range ±{self.out_max:g}")
        return out

    def out_of_range(self, axis: str) -> list[str]:
        """The gains outside ArduCopter's documented ranges (:data:`DOCUMENTED_RANGES`):
        the vehicle takes them, but they are beyond what ArduPilot calls a usable gain."""
        x = axis_code(axis)
        out = []
        for sfx, (lo, hi) in DOCUMENTED_RANGES[axis_name(axis)].items():
            v = getattr(self.gains, SUFFIXES[sfx])
            if not lo <= v <= hi:
                out.append(f"ATC_RAT_{x}_{sfx} = {v:.4g} outside ArduCopter's range {lo:g}-{hi:g}")
        return out

    def design_plant(self, plant: Plant) -> Plant:
        return error_filtered_plant(plant, self.gains.flte_hz)


#: Derivative filter cut-offs the design may fly, as factors of ArduCopter's default FLTD
#: for the axis (20 Hz): the default first, then twice it. The filter's lag is what holds
#: the loop's phase margin at the faster pole pairs (on the SITL hexarotor at 20 Hz,
#: 32 rad/s was the fastest pair with 50° as flown; at 40 Hz, 40 rad/s), while the gyro
#: filter before it (INS_GYRO_FILTER) still takes the noise the D term would amplify.
#: The choices never start from the vehicle's own FLTD: a design that took twice the
#: vehicle's value made every autotune double it again (20, 40, 80, 100 Hz) on one model.
FLTD_FACTORS = (1.0, 2.0)
#: Highest derivative filter cut-off, as a share of the loop rate.
FLTD_MAX_PER_LOOP_RATE = 0.25
#: KP tried along each pole pair's root locus (multiples of the smallest that keeps the
#: −mα rule; :attr:`hexagcs.autopilots.loopmodel.LoopModel.kp_steps`): the design flies
#: the smallest that keeps the phase margin as flown.
KP_STEPS = (1.0, 1.1, 1.2, 1.35, 1.5, 1.7, 2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0)


def derivative_filter_choices(fltd_hz: float | None, rate_hz: float, axis: str) -> list[float]:
    """The FLTD values (Hz) a design may fly: :data:`FLTD_FACTORS` of ArduCopter's default
    for the axis, at most :data:`FLTD_MAX_PER_LOOP_RATE` of the loop rate ``rate_hz``. The
    vehicle's value ``fltd_hz`` only matters when it is 0: a filter switched off stays off.
    The same model thus gets the same filter however often it is tuned."""
    if fltd_hz is not None and float(fltd_hz) <= 0.0:
        return [0.0]
    base = DEFAULT_GAINS[axis_name(axis)].fltd_hz
    top = FLTD_MAX_PER_LOOP_RATE * rate_hz
    out: list[float] = []
    for f in FLTD_FACTORS:
        v = min(base * f, max(top, base))
        if v not in out:
            out.append(v)
    return out


#: ATC_ACCEL_R/P/Y_MAX: ArduCopter's limit on the acceleration of every rate target it
#: gives the rate loop, in cdeg/s², with the parameter's documented range (cdeg/s²; 0
#: switches the shaping off, which hexagcs never writes) and, as the low end, the value
#: ArduPilot's documentation calls very slow.
ACCEL_PARAMS = {
    "roll": ("ATC_ACCEL_R_MAX", 30000.0, 180000.0),
    "pitch": ("ATC_ACCEL_P_MAX", 30000.0, 180000.0),
    "yaw": ("ATC_ACCEL_Y_MAX", 9000.0, 72000.0),
}
#: Share of the ±1 output range the acceleration limit stands for: the rest stays for the
#: feedback, the other axes and the thrust. ArduPilot's AutoTune measured about 0.3 of
#: the identified acceleration per output on the SITL hexarotor's roll (5500°/s²).
ACCEL_OUTPUT_SHARE = 0.25
CDEG = 100.0 * 180.0 / math.pi  # cdeg per rad


def accel_limit_params(axis: str, plant: Plant) -> tuple[dict[str, float], list[str]]:
    """``ATC_ACCEL_x_MAX`` for the acceleration :data:`ACCEL_OUTPUT_SHARE` of the output
    gives on ``plant`` (:func:`hexagcs.tune.shaping.acceleration_limit`), within the
    parameter's range, and a note saying how it was chosen (no parameter, and a note
    why, when the model gives no acceleration per output)."""
    name, low, high = ACCEL_PARAMS[axis_name(axis)]
    lim = acceleration_limit(plant, ACCEL_OUTPUT_SHARE, low / CDEG, high / CDEG)
    if lim is None:
        return {}, [f"{name} left as it is: the model gives no acceleration per output"]
    value = float(round(lim.value * CDEG, -2))
    return {name: value}, [_accel_note(name, value, lim)]


def _accel_note(name: str, value: float, lim: AccelLimit) -> str:
    deg = 180.0 / math.pi
    text = (
        f"{name} {value:.0f} cdeg/s²: the model gives {lim.per_output * deg:.0f}°/s² "
        f"per unit of output, {lim.model * deg:.0f}°/s² at {lim.share:g} of it"
    )
    if lim.bounded == "max":
        text += " (above the parameter's documented range: its maximum)"
    elif lim.bounded == "min":
        text += " (below what ArduPilot calls very slow: that instead)"
    return text


def error_filtered_plant(plant: Plant, flte_hz: float) -> Plant:
    """G(s)/(1 + s/(2π·FLTE)): the plant behind AC_PID's error filter (unchanged for 0)."""
    if flte_hz <= 0.0:
        return plant
    tau = 1.0 / (2.0 * math.pi * flte_hz)
    return Plant(plant.num, tuple(np.polymul(plant.D, [tau, 1.0])), plant.delay)


def from_design(
    kp: float,
    ki: float,
    kd: float,
    axis: str,
    *,
    ff: float = 0.0,
    imax: float | None = None,
    fltt_hz: float | None = None,
    flte_hz: float | None = None,
    fltd_hz: float | None = None,
) -> ACPIDGains:
    """AC_PID parameters for continuous gains of chapter 6 (1:1) and chosen filters.

    Unset filters and IMAX keep ArduCopter's defaults for the axis.
    """
    base = DEFAULT_GAINS[axis_name(axis)]
    return ACPIDGains(
        p=kp,
        i=ki,
        d=kd,
        ff=ff,
        imax=base.imax if imax is None else imax,
        fltt_hz=base.fltt_hz if fltt_hz is None else fltt_hz,
        flte_hz=base.flte_hz if flte_hz is None else flte_hz,
        fltd_hz=base.fltd_hz if fltd_hz is None else fltd_hz,
    )


def replay_rate_log(
    gains: ACPIDGains,
    time_s: ArrayLike,
    target: ArrayLike,
    measurement: ArrayLike,
    limit: ArrayLike | None = None,
    initial: tuple[float, float, float, float] | None = None,
) -> NDArray[np.float64]:
    """The outputs AC_PID computes for one axis of a log recorded at the loop rate.

    ``time_s``, ``target`` and ``measurement`` are the RATE records' time, desired rate and
    rate (RDes, R …) in s and rad/s; ``limit`` the mixer's flag per record (bit 0 of
    PIDR/PIDP/PIDY.Flags), ``initial`` the state at the first record (PIDR's Tar, Err,
    D/KD, I), without which the replay starts as after a reset. ArduCopter writes RATE
    after its attitude controller has set the next target, so a record's RDes is what the
    rate controller runs on at the next record; each step uses the logged period, as
    ArduCopter passes its measured loop time. Returns one output per record from the
    second on (RATE.ROut, POut, YOut there).
    """
    t = np.asarray(time_s, dtype=float)
    r = np.asarray(target, dtype=float)
    y = np.asarray(measurement, dtype=float)
    if not (t.shape == r.shape == y.shape) or t.ndim != 1 or t.size < 2:
        raise ValueError("time, target and measurement must be 1-D arrays of one length ≥ 2")
    flags = None if limit is None else np.asarray(limit, dtype=bool)
    # With the logged flags the mixer's saturation is known; ROut itself is not clamped.
    pid = ACPID(gains, out_max=OUT_MAX if flags is None else math.inf)
    if initial is not None:
        pid.load_state(*initial)
    else:
        pid.reset(r[0], y[0])
        pid.update(r[0], y[0])
    out = np.empty(t.size - 1)
    for k in range(1, t.size):
        lim = None if flags is None else bool(flags[k])
        out[k - 1] = pid.update(r[k - 1], y[k], limit=lim, dt=t[k] - t[k - 1])
    return out


class ArduCopterLoop(LoopModel):
    """ArduCopter's rate loop: AC_PID at ``SCHED_LOOP_RATE`` with its target, error and
    derivative filters, output normalised to ±1, its targets shaped by the acceleration
    limits ``ATC_ACCEL_x_MAX``."""

    key = "arducopter"
    cli_name = "arducopter"
    rate_hz = LOOP_RATE_HZ
    out_max = OUT_MAX
    omega_grid = FAST_OMEGA_GRID
    # Behind the gyro filter the smallest KP of the −mα rule leaves D too small to hold
    # the margin at the fast pole pairs: on a SITL roll model with the filter known, the
    # fastest pair the rule allows (λ = −22.4 ± 22.9j) had D < 0 there and 52° as flown
    # at 2.5 times it (P 0.137, D 0.0010); designed on a reduction at the smallest KPs
    # before, roll took 32 rad/s with 50° and P 0.104, D 0.0003, and rose 1.22 times
    # slower than AutoTune's in ACRO.
    kp_steps = KP_STEPS
    # The rate plant behind AC_PID is the motors' lag and the body at the least (and on
    # roll and pitch the gyro filter): a first-order model of a yaw campaign (OE(1,1,1),
    # 97.6 % against the P2's 99.2 %) took λ = −10.8 ± 5.2j where the P2 took −7.2 ± 3.5j,
    # was predicted at 22.1 % and flew 30.8 % (the P2 predicted it at 27.5 %).
    min_plant_poles = 2
    log_kind = "dataflash"

    def controller(
        self,
        kp: float,
        ki: float,
        kd: float,
        axis: str,
        *,
        rate_hz: float | None = None,
        out_max: float | None = None,
        imax: float | None = None,
        ff: float = 0.0,
        fltt_hz: float | None = None,
        flte_hz: float | None = None,
        fltd_hz: float | None = None,
        **_: Any,
    ) -> ACPID:
        gains = from_design(
            kp, ki, kd, axis, ff=ff, imax=imax, fltt_hz=fltt_hz, flte_hz=flte_hz, fltd_hz=fltd_hz
        )
        return ACPID(
            gains,
            rate_hz=self.rate_hz if rate_hz is None else float(rate_hz),
            out_max=self.out_max if out_max is None else float(out_max),
        )

    def design_plant(self, plant: Plant, axis: str, flte_hz: float | None = None) -> Plant:
        # ArduPilot filters the error before P, I and D (FLTE, 2.5 Hz on yaw by default):
        # the poles are placed for the plant with that filter in series.
        flte = from_design(0.0, 0.0, 0.0, axis, flte_hz=flte_hz).flte_hz
        return error_filtered_plant(plant, flte)

    def settings_choices(
        self, settings: Mapping[str, float], rate_hz: float, axis: str
    ) -> list[dict[str, float]]:
        settings = dict(settings)
        if settings.pop("fltd_fixed", 0.0):
            # the joint filter and gain design chose FLTD with the gyro's noise in view
            return [settings]
        choices = derivative_filter_choices(settings.get("fltd_hz"), rate_hz, axis)
        return [{**settings, "fltd_hz": f} for f in choices]

    def setting_changes(
        self, settings: Mapping[str, float], params: Mapping[str, float], axis: str
    ) -> list[str]:
        name = f"ATC_RAT_{axis_code(axis)}_FLTD"
        own, new = settings.get("fltd_hz"), params.get(name)
        if own is None or new is None or math.isclose(own, new, abs_tol=1e-6):
            return []
        if settings.get("fltd_fixed"):
            why = "chosen with the filters against the gyro's noise (hexagcs autotune --filters)"
        elif new > own:
            why = (
                "the fastest pole pair that kept the phase margin as flown needs the D term's "
                "lag lower; the gyro's noise on D was not looked at (autotune --filters does)"
            )
        else:
            why = (
                f"ArduCopter's default for the axis: the design's choices are "
                f"{', '.join(f'{f:g}' for f in derivative_filter_choices(None, 1e9, axis))} Hz, "
                "never the vehicle's own value"
            )
        return [f"{name} {own:g} → {new:g} Hz: {why}"]

    def target_shaping(self, axis: str, plant: Plant) -> tuple[dict[str, float], list[str]]:
        return accel_limit_params(axis, plant)

    def controller_line(self, loop: Any, ctl: RateController | None) -> str:
        rate = ctl.rate_hz if ctl is not None else loop.rate_hz
        out = ctl.out_max if ctl is not None else loop.out_max
        return (
            f"checked as ArduCopter's AC_PID at SCHED_LOOP_RATE {rate:g} Hz, output "
            f"normalised to +/-{out:g} (design plant includes the FLTE filter)"
        )

    def verification_step(
        self,
        plant: Plant,
        controller: RateController,
        params: Mapping[str, float],
        axis: str,
        rate: float,
        step_s: float,
    ) -> dict[str, NDArray[np.float64]]:
        # The verification flies its steps on ACRO's sticks: the rate loop gets the
        # stick's rate shaped and corrected by the attitude loop
        # (:mod:`hexagcs.autopilots.arducopter.acro`).
        from hexagcs.autopilots.arducopter.acro import acro_axis, acro_step

        return acro_step(plant, controller, acro_axis(params, axis), rate, step_s)

    def flown_controller(self, params: Mapping[str, float], axis: str) -> RateController:
        rate = params.get("SCHED_LOOP_RATE", LOOP_RATE_HZ)
        return ACPID(gains_from_params(params, axis), rate_hz=rate)

    def flown_pid(self, params: Mapping[str, float], axis: str) -> tuple[float, float, float]:
        g = gains_from_params(params, axis)
        return g.p, g.i, g.d

    def rate_signals(self, axis: str) -> tuple[tuple[str, str], tuple[str, str]]:
        code = {"roll": "R", "pitch": "P", "yaw": "Y"}[axis]
        return ("RATE", f"{code}Des"), ("RATE", code)
