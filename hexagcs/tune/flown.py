"""What the gains a vehicle flew did, as the model predicts it, from that flight's log.

``hexagcs tune MODEL.json --autopilot arducopter|px4 --log FLIGHT.bin|.ulg`` reads the rate
gains the vehicle flew (the log's parameters at the window), shows them beside the new ones,
and flies the model in closed loop with them: the autopilot's discrete controller
(:mod:`hexagcs.tune.controllers`) driven by the logged rate target, against the identified
plant from rest. The fit of that prediction to the logged rate (MATLAB's ``compare``:
100·(1 − ‖y − ŷ‖/‖y − mean y‖)) says whether the model explains the vehicle as it flew;
near 100 the new gains' checks can be trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.autopilots.loops import loop_model
from hexagcs.errors import UsageError
from hexagcs.tune.controllers import RateController
from hexagcs.tune.controllers.base import discrete_plant
from hexagcs.tune.plant import Plant


def fit_pct(measured: ArrayLike, predicted: ArrayLike) -> float:
    """100·(1 − ‖y − ŷ‖ / ‖y − mean(y)‖): 100 is a perfect prediction, 0 the mean's."""
    y = np.asarray(measured, dtype=float)
    yh = np.asarray(predicted, dtype=float)
    spread = np.linalg.norm(y - np.mean(y))
    if spread == 0 or not np.all(np.isfinite(yh)):
        return -math.inf
    return float(100.0 * (1.0 - np.linalg.norm(y - yh) / spread))


def simulate_reference(
    plant: Plant,
    controller: RateController,
    t: ArrayLike,
    target: ArrayLike,
    sim_rate_hz: float = 1200.0,
) -> NDArray[np.float64]:
    """The plant's rate at the times ``t`` when ``controller`` follows ``target`` from rest.

    The controller runs every period on the target held from the latest sample at or before
    its time (zero-order hold of the log) and on the plant output sampled there; the plant
    is ZOH-discretised at the fine rate with its delay in whole fine steps, as in
    :func:`hexagcs.tune.controllers.simulate_step`.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(target, dtype=float)
    if t.shape != r.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("t and target must be 1-D arrays of one length ≥ 2")
    ts = controller.ts
    sub = max(1, round(sim_rate_hz / controller.rate_hz))
    h = ts / sub
    ad, bd, cd, dd, nd = discrete_plant(plant, h)
    n = int(math.ceil((t[-1] - t[0]) / h)) + 1
    fine_t = t[0] + np.arange(n) * h
    line = [0.0] * nd
    x = np.zeros(ad.shape[0])
    controller.reset(float(r[0]), 0.0)
    controller.update(float(r[0]), 0.0)
    idx = np.clip(np.searchsorted(t, fine_t, side="right") - 1, 0, t.size - 1)
    u_cmd = u_in = 0.0
    y_fine = np.empty(n)
    for i in range(n):
        y = float(cd @ x) + dd * u_in
        if i % sub == 0:
            u_cmd = controller.update(float(r[idx[i]]), y)
        if nd:
            line.append(u_cmd)
            u_in = line.pop(0)
        else:
            u_in = u_cmd
        y_fine[i] = y
        x = ad @ x + bd * u_in
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e12:
            y_fine[i:] = np.nan
            break
    return np.interp(t, fine_t, y_fine)


@dataclass(frozen=True)
class FlownLoop:
    """A logged stretch of one axis's rate loop and the gains that flew it."""

    source: str
    axis: str
    t: NDArray[np.float64]
    target: NDArray[np.float64]
    rate: NDArray[np.float64]
    params: dict[str, float]
    controller: RateController


def flown_loop(
    path: str | Path, axis: str, autopilot: str, window: tuple[float, float] | None = None
) -> FlownLoop:
    """The rate target, the rate and the flown gains of ``axis`` from a log.

    ArduPilot: RATE's RDes/PDes/YDes and R/P/Y with the ATC_RAT_* parameters; PX4:
    vehicle_rates_setpoint and vehicle_angular_velocity with MC_*RATE_*. Without
    ``window`` the longest airborne stretch is used.

    Raises
    ------
    hexagcs.logfiles.flightlog.LogError
        When the log lacks the signals, or the window holds no airborne samples.
    UsageError
        When the log is of another autopilot than ``autopilot``.
    """
    from hexagcs.logfiles import kind_of, load
    from hexagcs.logfiles.flightlog import LogError
    from hexagcs.logfiles.signals import Signal, SignalChoice, align

    model = loop_model(autopilot)
    kind = kind_of(path)
    if kind != model.log_kind:
        raise UsageError(f"{Path(path).name} is a {kind} log, not one of {autopilot}")
    (t_topic, t_field), (r_topic, r_field) = model.rate_signals(axis)
    choice = SignalChoice(axis, Signal(t_topic, (t_field,)), Signal(r_topic, (r_field,)))
    log = load(path, list(dict.fromkeys((t_topic, r_topic))))
    if window is None:
        if not log.airborne:
            raise LogError(f"{Path(path).name}: the log shows no flight")
        window = max(log.airborne, key=lambda iv: iv[1] - iv[0])
    aligned = align(log, choice, *window)
    t0 = float(aligned.t[0])
    from hexagcs.logfiles.ident import flown_parameters

    params = flown_parameters(log, axis, t0)
    ctl = model.flown_controller(params, axis)
    return FlownLoop(
        source=Path(path).name,
        axis=axis,
        t=aligned.t,
        target=aligned.u,
        rate=aligned.y,
        params=params,
        controller=ctl,
    )


def predict(plant: Plant, loop: FlownLoop) -> tuple[NDArray[np.float64], float]:
    """The model's rate under the flown gains and target, and its fit to the logged rate (%)."""
    predicted = simulate_reference(plant, loop.controller, loop.t, loop.target)
    return predicted, fit_pct(loop.rate, predicted)
