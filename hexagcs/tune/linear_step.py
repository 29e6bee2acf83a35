"""How large a verification rate step may be and still be the design's linear step.

The design's closed loop (6.3) and the set-point weights chosen for it describe the rate
loop with its limits inactive. A step whose controller output reaches what the vehicle
can deliver, or whose integral term reaches its limit (``IMAX``), is another response:
slower where the output is held at the limit, calmer or creeping where the integral is
held. On hexa-sitl with four times the inertia, the yaw design (KP 926 %/(rad/s)) asked
for over 300 % of output on a 20°/s step; the vehicle delivered 61-87 % of
``ATC_OUT_MAX`` for 1.3 s (its rotors clip before the output limit: the mixer gives
yaw what thrust, roll and pitch leave) and its step never reached 90 % of the target.

:func:`linear_step_deg_s` picks the largest step of :data:`STEP_GRID_DEG_S` that flies as
the linear loop does with the output held to a share of its limit (what the vehicle
still delivers) and the integrator limit in place: that step measures the design.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np

from hexagcs.tune.analysis import step_metrics
from hexagcs.tune.controllers.base import RateController, simulate_step
from hexagcs.tune.plant import Plant

#: Verification steps tried (deg/s), largest first: the standard 20°/s down to 5°/s, the
#: smallest whose peak hexa-sitl's gyro noise (0.005 rad/s RMS, 6 % of 5°/s) still
#: lets the verification read without flying it again larger.
STEP_GRID_DEG_S = (20.0, 15.0, 10.0, 7.0, 5.0)
#: A limited step flies as the linear one where its overshoot is within this many points
#: of the linear step's and its 10-90 % rise within this share of it.
AGREE_PTS = 1.0
AGREE_RISE = 0.05


def with_limits(ctl: RateController, out_max: float, imax: float | None = None) -> RateController:
    """A fresh copy of ``ctl`` whose output is limited to ±``out_max`` and, where it has
    one and ``imax`` is given, its integral term to ±``imax``."""
    out = copy.deepcopy(ctl)
    out.out_max = float(out_max)
    if imax is not None and hasattr(out, "imax"):
        out.imax = float(imax)  # type: ignore[attr-defined]
    out.reset()
    return out


def unlimited(ctl: RateController) -> RateController:
    """``ctl`` with no output or integrator limit: the linear loop."""
    return with_limits(ctl, math.inf, math.inf)


def step_figures(
    plant: Plant, ctl: RateController, amplitude: float, duration: float, sim_rate_hz: float
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(overshoot %, 10-90 % rise s, t, y / amplitude) of a rate step of ``amplitude`` rad/s
    flown by ``ctl`` against ``plant`` for ``duration`` s (inf figures where it diverges)."""
    t, y, _ = simulate_step(plant, ctl, amplitude, duration, sim_rate_hz)
    y = y / amplitude
    if not np.all(np.isfinite(y)):
        return math.inf, math.inf, t, y
    m = step_metrics(t, y, 1.0)
    return m.overshoot_pct, m.rise_s, t, y


def agrees(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the steps of figures ``a`` and ``b`` ((overshoot %, rise s)) agree within
    :data:`AGREE_PTS` and :data:`AGREE_RISE` (of ``b``'s rise)."""
    (os_a, rise_a), (os_b, rise_b) = a, b
    if not all(math.isfinite(x) for x in (os_a, os_b, rise_a, rise_b)) or rise_b <= 0.0:
        return False
    return abs(os_a - os_b) <= AGREE_PTS and abs(rise_a / rise_b - 1.0) <= AGREE_RISE


def linear_step_deg_s(
    plant: Plant,
    ctl: RateController,
    duration: float,
    output_share: float,
    sim_rate_hz: float = 1200.0,
    grid: Sequence[float] = STEP_GRID_DEG_S,
) -> tuple[float, bool]:
    """The largest step of ``grid`` (deg/s) whose flight by ``ctl`` against ``plant``, its
    output limited to ``output_share`` of ``ctl.out_max`` and its integral term to its own
    limit, agrees with the linear loop's step (:func:`agrees`); and True. The smallest
    of ``grid`` and False where none does: that step is the least far from linear."""
    lin = step_figures(plant, unlimited(ctl), 1.0, duration, sim_rate_hz)[:2]
    out_max = output_share * ctl.out_max
    for deg_s in grid:
        amp = math.radians(deg_s)
        got = step_figures(plant, with_limits(ctl, out_max), amp, duration, sim_rate_hz)[:2]
        if agrees(got, lin):
            return float(deg_s), True
    return float(grid[-1]), False
