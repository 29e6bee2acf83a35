"""ArduCopter's settings from the plant across the envelope: its thrust curve
(``MOT_THST_EXPO``, ``MOT_SPIN_MIN``) and battery scaling (``MOT_BAT_VOLT_MAX``/``MIN``);
its thrust linearisation then divides out the curve and the battery, so that the rate
loop sees one plant gain."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hexagcs.tune.envelope_advice import EnvelopePoint, columns
from hexagcs.tune.thrust_curve import fit_thrust_curve

#: A fitted spin-up throttle this close to the lowest throttle flown sits on the fit's bound.
SPIN_MARGIN = 0.02


def arducopter_advice(points: Sequence[EnvelopePoint]) -> dict:
    """``MOT_THST_EXPO``, ``MOT_SPIN_MIN`` and, with two batteries, ``MOT_BAT_VOLT_*``."""
    a, v, g = columns(points)
    free_spin = len(points) >= 3
    fit = fit_thrust_curve(a, v, g, spin_min=None if free_spin else 0.0)
    notes = []
    if free_spin and fit.spin_min > min(a) - SPIN_MARGIN:
        # pinned at its bound, the lowest throttle flown: not a spin-up point but a curve
        # that cannot follow the gains otherwise
        notes.append(
            f"MOT_SPIN_MIN not fitted: the points put it at the lowest throttle flown "
            f"({min(a):.2f}); keep the vehicle's"
        )
        free_spin = False
        fit = fit_thrust_curve(a, v, g, spin_min=0.0)
    params = {"MOT_THST_EXPO": round(fit.expo, 3)}
    notes.insert(
        0, f"quadratic thrust curve fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"
    )
    if free_spin:
        params["MOT_SPIN_MIN"] = round(fit.spin_min, 3)
    if fit.expo < 0.25:
        notes.append(
            "MOT_THST_EXPO below ArduPilot's documented 0.25: the thrust flattens with "
            "throttle (ArduCopter accepts down to -1)"
        )
    if np.ptp(v) > 0.03 * max(v):
        params["MOT_BAT_VOLT_MAX"] = round(max(v), 2)
        params["MOT_BAT_VOLT_MIN"] = round(min(v), 2)
    else:
        notes.append("one battery voltage flown: MOT_BAT_VOLT_MAX/MIN not fitted")
    return {"params": params, "fit": fit.to_dict(), "notes": notes}
