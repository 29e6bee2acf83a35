"""PX4's multicopter rate controller (``RateControl``, ``MC_ROLLRATE_*`` …) as it flies.

Once per gyro publication Ts (``IMU_GYRO_RATEMAX``, 400 Hz by default), with the rate
set-point r and the measured rate y in rad/s:

    a     = low-pass IMU_DGYRO_CUTOFF of (y[k] − y[k−1])/Ts   (angular acceleration)
    u     = K·P·e + I − K·D·a + FF·r,   e = r − y             (normalised torque, ±1)
    I     ← clamp(I + f(e)·K·I_gain·e·Ts, ±INT_LIM)           (after the output)

so D acts on the measurement only (no kick on set-point steps, and the closed-loop zeros
differ from a PID on the error), the integral enters the output one sample late, and
f(e) = max(0, 1 − (e/400°/s)²) weakens integration on large errors. While the control
allocator reports saturation in one direction the error that would push further is not
integrated. K multiplies P, I and D but not FF (PX4 PR #12472), so that the ideal form
K·(1 + 1/(s·Ti) + s·Td) can be set: the design's parallel gains KP, KI, KD become
K = KP, P = 1, I = KI/KP = 1/Ti, D = KD/KP = Td. The D-term filter is PX4's first-order
AlphaFilter (IMU_DGYRO_CUTOFF, 0 = off); the gyro's own low-pass (IMU_GYRO_CUTOFF) is
part of the identified plant.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.autopilots.base import AXIS_CODES, FAST_OMEGA_GRID, LoopModel
from hexagcs.errors import UsageError
from hexagcs.tune.controllers.base import (
    RateController,
    check_finite,
    first_order_lowpass_alpha,
    lowpass_response,
    z_inverse,
)
from hexagcs.tune.gains import axis_code

LOOP_RATE_HZ = 400.0
OUT_MAX = 1.0
I_FACTOR_RATE = math.radians(400.0)  # error at which integration stops entirely
NAMES = {"RLL": ("MC_ROLLRATE", "MC_RR_INT_LIM"), "PIT": ("MC_PITCHRATE", "MC_PR_INT_LIM"),
         "YAW": ("MC_YAWRATE", "MC_YR_INT_LIM")}  # fmt: skip


@dataclass(frozen=True)
class PX4RateGains:
    """One axis's PX4 rate-controller parameters (``MC_*RATE_K/P/I/D/FF``, ``MC_*R_INT_LIM``)
    and the D-term filter cutoff ``IMU_DGYRO_CUTOFF`` (Hz, shared by the axes)."""

    k: float
    p: float
    i: float
    d: float
    ff: float = 0.0
    int_lim: float = 0.3
    dgyro_cutoff_hz: float = 30.0

    def __post_init__(self) -> None:
        check_finite(asdict(self))

    def params(self, axis: str) -> dict[str, float]:
        prefix, lim = NAMES[axis_code(axis)]
        return {
            f"{prefix}_K": self.k,
            f"{prefix}_P": self.p,
            f"{prefix}_I": self.i,
            f"{prefix}_D": self.d,
            f"{prefix}_FF": self.ff,
            lim: self.int_lim,
        }


class PX4RateControl(RateController):
    """``RateControl::update`` + ``updateIntegral`` for one axis, with the allocator's
    saturation flags modelled as the previous output having reached ±``out_max``."""

    autopilot = "px4"

    def __init__(
        self, gains: PX4RateGains, *, rate_hz: float = LOOP_RATE_HZ, out_max: float = OUT_MAX
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"loop rate must be > 0 Hz, got {rate_hz}")
        self.gains = gains
        self.rate_hz, self.out_max = float(rate_hz), float(out_max)
        self._ad = first_order_lowpass_alpha(gains.dgyro_cutoff_hz, self.ts)
        self.reset()

    def reset(self, target: float = 0.0, measurement: float = 0.0) -> None:
        self._prev_y = measurement
        self._accel = 0.0
        self._integral = 0.0
        self._sat = 0  # +1 / −1: the allocator saturated in that direction last sample

    def update(self, target: float, measurement: float) -> float:
        g, ts = self.gains, self.ts
        raw = (measurement - self._prev_y) / ts
        self._prev_y = measurement
        self._accel += self._ad * (raw - self._accel)
        e = target - measurement
        u = g.k * g.p * e + self._integral - g.k * g.d * self._accel + g.ff * target
        if self._sat > 0:
            e = min(e, 0.0)
        elif self._sat < 0:
            e = max(e, 0.0)
        factor = max(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
        integral = self._integral + factor * g.k * g.i * e * ts
        if math.isfinite(integral):
            self._integral = min(max(integral, -g.int_lim), g.int_lim)
        self._sat = 1 if u >= self.out_max else -1 if u <= -self.out_max else 0
        return min(max(u, -self.out_max), self.out_max)

    def reset_many(self, n: int) -> None:
        """Start ``n`` loops side by side from rest, for :meth:`update_many`."""
        self._many = {k: np.zeros(n) for k in ("prev_y", "accel", "integral", "sat")}

    def update_many(self, target: float, measurement: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`update` for ``n`` loops at once (one target, one measurement each, after
        :meth:`reset_many`): the same arithmetic on arrays, so that many noisy flights of
        one design cost about one (:func:`hexagcs.autopilots.px4.plant.fly_noisy`)."""
        g, ts, st = self.gains, self.ts, self._many
        y = np.asarray(measurement, dtype=float)
        st["accel"] += self._ad * ((y - st["prev_y"]) / ts - st["accel"])
        st["prev_y"] = y.copy()
        e = target - y
        u = g.k * g.p * e + st["integral"] - g.k * g.d * st["accel"] + g.ff * target
        e = np.where(
            st["sat"] > 0, np.minimum(e, 0.0), np.where(st["sat"] < 0, np.maximum(e, 0.0), e)
        )
        factor = np.maximum(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
        integral = st["integral"] + factor * g.k * g.i * e * ts
        ok = np.isfinite(integral)
        st["integral"] = np.where(ok, np.clip(integral, -g.int_lim, g.int_lim), st["integral"])
        st["sat"] = np.where(u >= self.out_max, 1.0, np.where(u <= -self.out_max, -1.0, 0.0))
        return np.clip(u, -self.out_max, self.out_max)

    def _pi(self, zi: NDArray[np.complex128]) -> NDArray[np.complex128]:
        g, ts = self.gains, self.ts
        return g.k * g.p + g.k * g.i * ts * zi / (1 - zi)

    def feedback_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        g, ts = self.gains, self.ts
        zi = z_inverse(omega, ts)
        return self._pi(zi) + g.k * g.d * lowpass_response(self._ad, zi) * (1 - zi) / ts

    def reference_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        return self._pi(z_inverse(omega, self.ts)) + self.gains.ff

    def params(self, axis: str) -> dict[str, float]:
        return self.gains.params(axis)


def from_design(
    kp: float,
    ki: float,
    kd: float,
    *,
    ff: float = 0.0,
    int_lim: float = 0.3,
    dgyro_cutoff_hz: float = 30.0,
) -> PX4RateGains:
    """PX4's ideal form for continuous gains: K = KP, P = 1, I = KI/KP, D = KD/KP.

    Raises
    ------
    UsageError
        For KP ≤ 0, which the ideal form cannot express.
    """
    if not kp > 0:
        raise UsageError(f"PX4's K form needs KP > 0, got {kp:g}")
    return PX4RateGains(
        k=kp, p=1.0, i=ki / kp, d=kd / kp, ff=ff, int_lim=int_lim, dgyro_cutoff_hz=dgyro_cutoff_hz
    )


class Px4Loop(LoopModel):
    """PX4's multicopter rate loop: RateControl at ``IMU_GYRO_RATEMAX``, D on the measured
    rate behind ``IMU_DGYRO_CUTOFF``, output normalised to ±1; it logs ULog."""

    key = "px4"
    cli_name = "px4"
    rate_hz = LOOP_RATE_HZ
    out_max = OUT_MAX
    omega_grid = FAST_OMEGA_GRID
    tune_options = ("dgyro_cutoff_hz",)
    log_kind = "ulog"
    gains_header = {"Stack": "PX4", "Vehicle": "Multi-Rotor"}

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
        dgyro_cutoff_hz: float = 30.0,
        **_: Any,
    ) -> PX4RateControl:
        gains = from_design(
            kp,
            ki,
            kd,
            ff=ff,
            int_lim=0.3 if imax is None else imax,
            dgyro_cutoff_hz=dgyro_cutoff_hz,
        )
        return PX4RateControl(
            gains,
            rate_hz=self.rate_hz if rate_hz is None else float(rate_hz),
            out_max=self.out_max if out_max is None else float(out_max),
        )

    def controller_line(self, loop: Any, ctl: RateController | None) -> str:
        rate = ctl.rate_hz if ctl is not None else loop.rate_hz
        out = ctl.out_max if ctl is not None else loop.out_max
        cutoff = f", IMU_DGYRO_CUTOFF {ctl.gains.dgyro_cutoff_hz:g} Hz" if ctl is not None else ""
        return (
            f"checked as PX4's RateControl at {rate:g} Hz (D on the measured rate{cutoff}), "
            f"output normalised to +/-{out:g}; ideal form: K = KP, P = 1, I = KI/KP, D = KD/KP"
        )

    def flown_controller(self, params: Mapping[str, float], axis: str) -> RateController:
        prefix, lim = NAMES[AXIS_CODES[axis]]
        defaults = PX4RateGains(1.0, 0.15, 0.2, 0.003)
        g = PX4RateGains(
            k=params.get(f"{prefix}_K", defaults.k),
            p=params.get(f"{prefix}_P", defaults.p),
            i=params.get(f"{prefix}_I", defaults.i),
            d=params.get(f"{prefix}_D", defaults.d),
            ff=params.get(f"{prefix}_FF", 0.0),
            int_lim=params.get(lim, defaults.int_lim),
            dgyro_cutoff_hz=params.get("IMU_DGYRO_CUTOFF", defaults.dgyro_cutoff_hz),
        )
        return PX4RateControl(g, rate_hz=params.get("IMU_GYRO_RATEMAX", LOOP_RATE_HZ))

    def flown_pid(self, params: Mapping[str, float], axis: str) -> tuple[float, float, float]:
        g = self.flown_controller(params, axis).gains
        return g.k * g.p, g.k * g.i, g.k * g.d  # the ideal form's K times P, I, D

    def rate_signals(self, axis: str) -> tuple[tuple[str, str], tuple[str, str]]:
        i = {"roll": 0, "pitch": 1, "yaw": 2}[axis]
        return ("vehicle_rates_setpoint", axis), ("vehicle_angular_velocity", f"xyz[{i}]")
