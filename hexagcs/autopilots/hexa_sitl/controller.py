"""hexa-sitl's rate PID, (4.3)–(4.5), as the vehicle flies it.

The controller is the vehicle's own :func:`sitl.flight.pid.pid_update`, so what is
checked is what flies: Euler backward at the loop rate Ts = 1/``SCHED_LOOP_HZ``,

    u[k] = KP·ep[k] + KI·Ts·Σe + KD·d[k],   ep = SPP·r − y,  e = r − y
    d[k] = Tf/(Tf + Ts)·d[k−1] + (ed[k] − ed[k−1])/(Tf + Ts),   Tf = KD·µ,  ed = SPW·r − y

with the integral term limited to ±IMAX and not integrated further into a saturated
output, and u limited to ±ATC_OUT_MAX (%). Error in rad/s, output virtual control in %.
As linear filters, u = C_r·r − C_y·y: C_y is (4.3), C_r the same with KP and KD times
the set-point weights SPP and SPW (:func:`pid_polys`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.autopilots.base import AXIS_CODES, LoopModel
from hexagcs.tune.controllers.base import RateController, z_inverse
from hexagcs.tune.gains import DEFAULT_TF, DEFAULTS, default_gain, onboard_gains, refusals
from sitl.flight.pid import PID_SIZE, pid_reset, pid_update


def discrete_pid_response(
    kp: float, ki: float, kd: float, tf: float, ts: float, omega: ArrayLike
) -> NDArray[np.complex128]:
    """F[z] of (4.3) at z = e^(jωTs), evaluated from :func:`pid_poly` (one model of the
    PID for the frequency response and the closed-loop identification alike)."""
    num, den = pid_poly(kp, ki, kd, tf, ts)
    zi = z_inverse(omega, ts)
    # pid_poly's coefficients are in ascending powers of z⁻¹; polyval wants descending
    return np.polyval(num[::-1], zi) / np.polyval(den[::-1], zi)


class HexaSitlPID(RateController):
    """One rate loop of hexa-sitl (gains in %/(rad/s), %/rad, %·s/rad; limits in %)."""

    autopilot = "hexa_sitl"

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        *,
        tf: float,
        spw: float = 1.0,
        spp: float = 1.0,
        imax: float = 20.0,
        out_max: float = 100.0,
        rate_hz: float = 60.0,
    ) -> None:
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.tf, self.spw, self.spp, self.imax = float(tf), float(spw), float(spp), float(imax)
        self.out_max, self.rate_hz = float(out_max), float(rate_hz)
        self._mu = self.tf / self.kd if self.kd != 0 else 0.0
        self._mem = np.zeros(PID_SIZE)
        self.reset()

    def reset(self, target: float = 0.0, measurement: float = 0.0) -> None:
        pid_reset(self._mem, 0, self.spw * target - measurement)

    def update(self, target: float, measurement: float) -> float:
        return float(
            pid_update(
                self._mem,
                0,
                target,
                measurement,
                self.kp,
                self.ki,
                self.kd,
                self._mu,
                self.spw,
                self.spp,
                self.imax,
                self.out_max,
                self.ts,
                0.0,
            )
        )

    def feedback_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        return discrete_pid_response(self.kp, self.ki, self.kd, self.tf, self.ts, omega)

    def reference_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        zi = z_inverse(omega, self.ts)
        d = self.kd * (1 - zi) / (self.tf * (1 - zi) + self.ts)
        return self.spp * self.kp + self.ki * self.ts / (1 - zi) + self.spw * d

    def _gains(self, axis: str):
        return onboard_gains(
            self.kp, self.ki, self.kd, axis, tf=self.tf, imax=self.imax, spw=self.spw,
            spp=self.spp,
        )  # fmt: skip

    def params(self, axis: str) -> dict[str, float]:
        return self._gains(axis).params()

    def refusals(self, axis: str) -> list[str]:
        return refusals(self._gains(axis))


def onboard_controller(kp: float, ki: float, kd: float, loop) -> HexaSitlPID:
    """hexa-sitl's rate PID with these gains, flown as ``loop`` (an
    :class:`hexagcs.tune.checks.OnboardLoop`) describes."""
    return HexaSitlPID(
        kp,
        ki,
        kd,
        tf=loop.tf,
        spw=loop.spw,
        spp=loop.spp,
        imax=loop.imax,
        out_max=loop.out_max,
        rate_hz=loop.rate_hz,
    )


def pid_poly(kp: float, ki: float, kd: float, tf: float, ts: float):
    """(4.3) as one fraction in z⁻¹: KP + KI·Ts/(1 − z⁻¹) + KD(1 − z⁻¹)/(Tf(1 − z⁻¹) + Ts)."""
    one_minus = np.array([1.0, -1.0])
    d_den = np.array([tf + ts, -tf])  # Tf(1 − z⁻¹) + Ts
    den = np.convolve(one_minus, d_den)
    num = kp * den
    num = num + np.concatenate((ki * ts * d_den, [0.0]))
    num = num + kd * np.convolve(one_minus, one_minus)
    return num, den


def pid_polys(
    kp: float, ki: float, kd: float, tf: float, ts: float, spp: float = 1.0, spw: float = 1.0
):
    """The two controller fractions of u = C_r·r − C_y·y in z⁻¹: C_y = :func:`pid_poly`,
    C_r the same with KP·``spp`` and KD·``spw`` (the derivative's filter Tf kept); one
    denominator. Returns ((C_y num, den), (C_r num, den))."""
    c_y = pid_poly(kp, ki, kd, tf, ts)
    c_r = pid_poly(spp * kp, ki, spw * kd, tf, ts)
    return c_y, c_r


def hexa_sitl_loop(params: Mapping[str, float], axis: str, injection: str) -> Any:
    """hexa-sitl's cascade (4.6)–(4.10) around one axis, limits inactive.

    The rate PID (4.3)–(4.5) gives u = C_r·ω_des − C_y·y, C_y the PID on the error and C_r
    the same with KP and KD times its set-point weights SPP and SPW (:func:`pid_polys`; both
    1 as shipped, C_r = C_y), ω_des = P_φ·(φ_cmd − φ̂) for roll and pitch,
    where the attitude estimate integrates the same filtered gyro each period,
    φ̂[k] = φ̂[k−1] + Ts·y[k] (its accelerometer correction, time constant AHRS_TAU, is
    left out: it acts below 0.1 Hz), and the position hold of the System ID mode is not
    modelled: a roll or pitch record flown with ``SID_POSHOLD`` gets no loop.
    ``injection`` is where the excitation enters:
    ``"angle"`` (the angle command), ``"rate"`` (the rate command) or ``"output"`` (added
    to the controller's output, Figure 5.3).

    Raises
    ------
    IdentError
        For an axis, injection or parameter set this does not describe.
    """
    from hexagcs.ident.closedloop import KnownLoop
    from hexagcs.ident.errors import IdentError

    key = AXIS_CODES.get(axis)
    if key is None:
        raise IdentError(f"no known loop for axis {axis!r}")
    if injection not in ("angle", "rate", "output"):
        raise IdentError(f"unknown injection {injection!r}")
    try:
        ts = 1.0 / float(params["SCHED_LOOP_HZ"])
        kp, ki, kd = (float(params[f"ATC_RAT_{key}_{g}"]) for g in ("P", "I", "D"))
        mu = float(params[f"ATC_RAT_{key}_MU"])
        spw = float(params.get(f"ATC_RAT_{key}_SPW", 1.0))
        spp = float(params.get(f"ATC_RAT_{key}_SPP", 1.0))
        k_ang = float(params[f"ATC_ANG_{key}_P"]) if axis != "yaw" else 0.0
    except (KeyError, TypeError, ValueError) as exc:
        raise IdentError(f"the vehicle's parameters lack the {axis} controller ({exc})") from None
    if not (0.0 <= spw <= 1.0 and 0.0 <= spp <= 1.0):
        raise IdentError(f"{axis}: set-point weights SPW {spw:g}, SPP {spp:g} outside 0…1")
    if axis == "yaw" and injection == "angle":
        raise IdentError("yaw has no angle loop")
    if axis != "yaw" and float(params.get("SID_POSHOLD", 0.0)):
        # the slow position loop closes around the angle loop during the excitation; left
        # out, it makes the indirect estimate of roll and pitch 15 dB wrong at 0.4 Hz
        raise IdentError(f"{axis}: the position hold flew with the excitation (SID_POSHOLD)")
    (c_num, c_den), (cr_num, _) = pid_polys(kp, ki, kd, kd * mu, ts, spp, spw)
    # F = C_y + C_r·K·Ts/(1 − z⁻¹) for roll and pitch (the angle loop closes through φ̂;
    # C_r and C_y share their denominator)
    if k_ang:
        integ_den = np.array([1.0, -1.0])
        y_num = np.convolve(c_num, integ_den) + np.concatenate((k_ang * ts * cr_num, [0.0]))
        y_den = np.convolve(c_den, integ_den)
    else:
        y_num, y_den = c_num, c_den
    if injection == "output":
        r_num, r_den = np.ones(1), np.ones(1)
    elif injection == "angle":
        if not k_ang:
            raise IdentError(f"{axis}: an angle excitation needs the angle P gain")
        r_num, r_den = k_ang * cr_num, c_den
    else:
        r_num, r_den = cr_num, c_den
    text = (f"hexa-sitl {axis}: {injection} excitation, "
            + (f"angle P {k_ang:g}, " if k_ang else "")
            + f"rate PID {kp:g}/{ki:g}/{kd:g} at {1 / ts:g} Hz"
            + (f", set-point weights SPP {spp:g} SPW {spw:g}" if (spp, spw) != (1.0, 1.0) else ""))  # fmt: skip
    return KnownLoop(
        tuple(map(float, r_num)), tuple(map(float, r_den)), tuple(map(float, y_num)),
        tuple(map(float, y_den)), ts, text,
    )  # fmt: skip


class HexaSitlLoop(LoopModel):
    """hexa-sitl's rate loop: its PID (4.3)–(4.5) at ``SCHED_LOOP_HZ``, output in % up to
    ``ATC_OUT_MAX``, the target taken as it comes; the one model of it that tuning, the
    indirect identification and the robust flights' gain mapping use."""

    key = "hexa_sitl"
    cli_name = "hexa-sitl"
    rate_hz = DEFAULTS["SCHED_LOOP_HZ"]
    out_max = DEFAULTS["ATC_OUT_MAX"]
    output_unit = " %"

    def default_imax(self, axis: str) -> float | None:
        return default_gain(axis, "IMAX")

    def flown_pid(self, params: Mapping[str, float], axis: str) -> tuple[float, float, float]:
        key = AXIS_CODES[axis]
        return tuple(  # type: ignore[return-value]
            float(params.get(f"ATC_RAT_{key}_{g}", default_gain(axis, g))) for g in ("P", "I", "D")
        )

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
        tf: float = DEFAULT_TF,
        spw: float = 1.0,
        spp: float = 1.0,
        **_: Any,
    ) -> HexaSitlPID:
        return HexaSitlPID(
            kp,
            ki,
            kd,
            tf=tf,
            spw=spw,
            spp=spp,
            imax=default_gain(axis, "IMAX") if imax is None else imax,
            out_max=self.out_max if out_max is None else float(out_max),
            rate_hz=self.rate_hz if rate_hz is None else float(rate_hz),
        )

    def loop_controller(self, kp: float, ki: float, kd: float, loop: Any) -> HexaSitlPID:
        return onboard_controller(kp, ki, kd, loop)

    def weighted(self, ctl: RateController, weights: Mapping[str, float]) -> HexaSitlPID:
        # SPP and SPW of the vehicle's PID; the rest of ctl (a HexaSitlPID) as it was
        spw = float(weights.get("spw", ctl.spw))  # type: ignore[attr-defined]
        spp = float(weights.get("spp", ctl.spp))  # type: ignore[attr-defined]
        return HexaSitlPID(
            ctl.kp, ctl.ki, ctl.kd, tf=ctl.tf, spw=spw, spp=spp,  # type: ignore[attr-defined]
            imax=ctl.imax, out_max=ctl.out_max, rate_hz=ctl.rate_hz,  # type: ignore[attr-defined]
        )  # fmt: skip

    def grid_controllers(
        self, d: Any, axis: str, loop: Any, choices: list[dict[str, float]]
    ) -> Iterator[RateController | None]:
        # The loop's own settings fly it (onboard_controller); gains outside the vehicle's
        # declared ranges are refused.
        g = onboard_gains(
            d.kp, d.ki, d.kd, axis, tf=loop.tf, imax=loop.imax, spw=loop.spw, spp=loop.spp
        )
        if not refusals(g):
            yield None

    def design_controller(
        self, axis: str, loop: Any, settings: Mapping[str, float]
    ) -> Callable[[Any], RateController] | None:
        return None  # the loop's own settings fly it (onboard_controller)

    def controller_line(self, loop: Any, ctl: RateController | None) -> str:
        return (
            f"derivative filter Tf = {loop.tf:.4g} s (MU = Tf/D); checked with "
            f"ATC_OUT_MAX {loop.out_max:g} %, SCHED_LOOP_HZ {loop.rate_hz:g}"
        )

    def known_loop(self, params: Mapping[str, float], axis: str, injection: str) -> Any:
        return hexa_sitl_loop(params, axis, injection)
