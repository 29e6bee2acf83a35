"""How hard the vehicle can accelerate about an axis, from its identified rate model.

Autopilots shape the rate target before the rate loop sees it: ArduCopter limits its
angular acceleration (``ATC_ACCEL_R/P/Y_MAX``), and a limit above what the motors can give
makes the loop chase a target it cannot follow, while one far below makes every stick
input slower than the loop. The identified plant G(s) of (6.2) goes from the rate
controller's output to the body rate, so its impulse response is the angular acceleration
per unit of output: its peak is what one unit of output gives at most, shortly after a
step. ArduPilot's AutoTune sets the same limits from the largest acceleration it measured
in its twitches; here it comes from the model the gains are designed on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from hexagcs.tune.plant import Plant

#: Horizon (s) of the impulse response searched for its peak: the acceleration right after
#: a step in output is what a target's acceleration limit is about; slower growth (a slow
#: unstable pole of a fitted model) is not the motors' authority.
PEAK_HORIZON_S = 0.3


@dataclass(frozen=True)
class AccelLimit:
    """An acceleration limit for one axis.

    Attributes
    ----------
    value : float
        The limit to fly, rad/s² (within the parameter's range).
    model : float
        What the model gives for the share of the output, rad/s².
    per_output : float
        Peak angular acceleration per unit of output, rad/s².
    share : float
        Share of the output range the limit stands for.
    bounded : str
        ``""``, ``"max"`` or ``"min"``: which end of the parameter's range cut the model's
        value.
    """

    value: float
    model: float
    per_output: float
    share: float
    bounded: str = ""


def peak_acceleration_per_output(plant: Plant, horizon_s: float = PEAK_HORIZON_S) -> float:
    """Peak angular acceleration (rad/s²) per unit of rate-controller output.

    The largest |impulse response| of N(s)/D(s) within ``horizon_s`` (the plant's delay only
    shifts it). NaN when the model has as many zeros as poles (an instant jump in rate: no
    finite acceleration to read) or gives no finite response.
    """
    num, den = np.asarray(plant.N, dtype=float), np.asarray(plant.D, dtype=float)
    if den.size < 2 or num.size >= den.size or not np.any(num):
        return math.nan
    t = np.linspace(0.0, horizon_s, 3001)
    try:
        _, h = scipy.signal.impulse((num, den), T=t)
    except (ValueError, np.linalg.LinAlgError):
        return math.nan
    peak = float(np.max(np.abs(h)))
    return peak if math.isfinite(peak) and peak > 0.0 else math.nan


def acceleration_limit(plant: Plant, share: float, low: float, high: float) -> AccelLimit | None:
    """The acceleration ``share`` of the output range gives, within [``low``, ``high``] rad/s².

    None when the model gives no acceleration per output (see
    :func:`peak_acceleration_per_output`).
    """
    if not (0.0 < share <= 1.0):
        raise ValueError(f"output share must be in (0, 1], got {share}")
    if not (0.0 <= low <= high):
        raise ValueError(f"acceleration range must have 0 ≤ low ≤ high, got [{low}, {high}]")
    per_output = peak_acceleration_per_output(plant)
    if not math.isfinite(per_output):
        return None
    model = share * per_output
    value, bounded = model, ""
    if model > high:
        value, bounded = high, "max"
    elif model < low:
        value, bounded = low, "min"
    return AccelLimit(value, model, per_output, share, bounded)
