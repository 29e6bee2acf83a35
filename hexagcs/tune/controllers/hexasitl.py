"""hexa-sitl's rate PID, (4.3)–(4.5), as the vehicle flies it.

The controller is the vehicle's own :func:`sitl.flight.pid.pid_update`, so what is
checked is what flies: Euler backward at the loop rate Ts = 1/``SCHED_LOOP_HZ``,

    u[k] = KP·e[k] + KI·Ts·Σe + KD·d[k]
    d[k] = Tf/(Tf + Ts)·d[k−1] + (ed[k] − ed[k−1])/(Tf + Ts),   Tf = KD·µ,  ed = SPW·r − y

with the integral term limited to ±IMAX and not integrated further into a saturated
output, and u limited to ±ATC_OUT_MAX (%). Error in rad/s, output virtual control in %.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.tune.controllers.base import RateController, z_inverse
from hexagcs.tune.gains import onboard_gains, refusals
from sitl.flight.pid import PID_SIZE, pid_reset, pid_update


def discrete_pid_response(
    kp: float, ki: float, kd: float, tf: float, ts: float, omega: ArrayLike
) -> NDArray[np.complex128]:
    """F[z] of (4.3) at z = e^(jωTs): KP + KI·Ts/(1 − z⁻¹) + KD·(1 − z⁻¹)/(Tf(1 − z⁻¹) + Ts)."""
    zi = z_inverse(omega, ts)
    return kp + ki * ts / (1 - zi) + kd * (1 - zi) / (tf * (1 - zi) + ts)


class HexaSitlPID(RateController):
    """One rate loop of hexa-sitl (gains in %/(rad/s), %/rad, %·s/rad; limits in %)."""

    autopilot = "hexa-sitl"

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        *,
        tf: float,
        spw: float = 1.0,
        imax: float = 20.0,
        out_max: float = 100.0,
        rate_hz: float = 60.0,
    ) -> None:
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.tf, self.spw, self.imax = float(tf), float(spw), float(imax)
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
        return self.kp + self.ki * self.ts / (1 - zi) + self.spw * d

    def _gains(self, axis: str):
        return onboard_gains(
            self.kp, self.ki, self.kd, axis, tf=self.tf, imax=self.imax, spw=self.spw
        )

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
        imax=loop.imax,
        out_max=loop.out_max,
        rate_hz=loop.rate_hz,
    )
