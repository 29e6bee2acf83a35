"""PX4's settings from the plant across the envelope: its thrust model factor
``THR_MDL_FAC`` (0..1), the curve starting at PX4's idle output."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hexagcs.tune.envelope_advice import EnvelopePoint, columns
from hexagcs.tune.thrust_curve import fit_thrust_curve


def px4_advice(points: Sequence[EnvelopePoint]) -> dict:
    """``THR_MDL_FAC`` (0..1), the curve starting at PX4's idle output."""
    fit = fit_thrust_curve(*columns(points), spin_min=0.0)
    fac = float(np.clip(fit.expo, 0.0, 1.0))
    notes = [
        f"quadratic thrust curve fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"
    ]
    if fit.expo < 0.0:
        notes.append(
            f"the fitted factor {fit.expo:.2f} is below 0 (thrust flattening with throttle), "
            "which THR_MDL_FAC cannot express: 0 (linear) set"
        )
    return {"params": {"THR_MDL_FAC": round(fac, 3)}, "fit": fit.to_dict(), "notes": notes}
