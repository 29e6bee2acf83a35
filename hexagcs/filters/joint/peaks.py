"""Each peak of the flight's gyro against a filter set: its attenuation on the gyro and on
the D path, and whether it meets its target (harmonics
:data:`~hexagcs.filters.analysis.HARMONIC_TARGET_DB`, fixed resonances
:data:`~hexagcs.filters.analysis.RESONANCE_TARGET_DB`). Everything here is pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hexagcs.filters import analysis
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.joint.study import NoiseStudy


def peak_rows(noise: NoiseStudy, fset: FilterSet) -> list[dict[str, Any]]:
    """Each peak's attenuation by the current and by ``fset``'s filters (dB, positive: down),
    on the gyro (what P and I see) and on the D path, and whether it meets its target."""
    rows = []
    for r in noise.pre:
        b = analysis._bin_of(noise.study, r["throttle"])
        thr = b.throttles or (b.throttle,)
        d_gain = [abs(fset.response(np.array([r["f_hz"]]), t, "d")[0]) ** 2 for t in thr]
        d_db = float(10 * np.log10(max(np.mean(d_gain), 1e-30)))
        att = -analysis.bin_gain_db(fset, r["f_hz"], b)
        harmonic = r["kind"].startswith("motor harmonic")
        target = (analysis.HARMONIC_TARGET_DB if harmonic
                  else analysis.RESONANCE_TARGET_DB if r["kind"] == "fixed resonance" else None)  # fmt: skip
        rows.append({
            "f_hz": r["f_hz"], "throttle": r["throttle"], "kind": r["kind"],
            "pre_db": r["pre_db"], "pre_is_estimate": r["pre_is_estimate"],
            "current_attenuation_db": -r["current_gain_db"], "attenuation_db": att,
            "d_path_attenuation_db": -d_db, "post_db": r["pre_db"] - att,
            "target_db": target, "met": None if target is None else bool(att >= target),
        })  # fmt: skip
    return rows


def attenuation_ok(rows: Sequence[dict]) -> bool:
    """Every peak with a target meets it."""
    return all(r["met"] is not False for r in rows)


def worst_shortfall(rows: Sequence[dict]) -> float:
    """The most any peak falls short of its target (dB; negative where every one is past
    it, 0 where none has a target)."""
    gaps = [r["target_db"] - r["attenuation_db"] for r in rows if r["target_db"] is not None]
    return max(gaps, default=0.0)
