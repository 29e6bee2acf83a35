"""hexa-sitl's settings from the plant across the envelope: its onboard gain schedule
``ATC_GS_*`` (``sitl/flight/schedule.py``), factor 1 at the point the gains were tuned at."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hexagcs.errors import HexaError
from hexagcs.tune.envelope_advice import EnvelopePoint, columns
from hexagcs.tune.thrust_curve import fit_gain_schedule


def hexa_sitl_advice(points: Sequence[EnvelopePoint], reference: str) -> dict:
    """``ATC_GS_*`` for hexa-sitl's schedule, factor 1 at the ``reference`` point."""
    ref = next((p for p in points if p.name == reference), None)
    if ref is None:
        raise HexaError(f"envelope: the reference point '{reference}' has no throttle or battery")
    fit = fit_gain_schedule(*columns(points), thr_ref=ref.throttle, v_ref=ref.battery_v)
    params = {
        "ATC_GS_ENABLE": 1.0,
        "ATC_GS_THR_REF": round(ref.throttle, 4),
        "ATC_GS_V_REF": round(ref.battery_v, 3),
        "ATC_GS_C1": round(fit.c1, 4),
        "ATC_GS_C2": round(fit.c2, 4),
        "ATC_GS_VEXP": round(float(np.clip(fit.vexp, 0.0, 3.0)), 3),
    }
    notes = [f"schedule fits the identified gains within {100 * fit.rms_rel:.1f} % RMS"]
    return {"params": params, "fit": fit.to_dict(), "notes": notes}
