"""Judging the draws: what passes, the failure rate with its confidence, the worst draws.

A draw passes when its flight was stable (see :mod:`hexagcs.robust.metrics`), its peak
attitude stayed under the abort bound, and on every axis the rate step overshot by at
most the design's overshoot plus a margin. The design's overshoot is the one the gains
were designed for where that is known (an autotune directory), otherwise what the nominal
vehicle (draw 0) flew. Gains hold when at least ``min_share`` of the flyable draws pass.
The failure rate comes with a Clopper-Pearson interval: with 300 draws and no failure
the truth may still be 1 % (the upper 95 % bound), which is why the default is not
tested on a handful.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CONFIDENCE = 0.95
PERCENTILES = (1, 5, 50, 95, 99)


@dataclass(frozen=True)
class Criteria:
    """What a design must hold on the draws (the defaults of ``hexagcs robust``).

    Attributes
    ----------
    min_share : float
        Share of flyable draws that must pass (0.99).
    overshoot_margin_pts : float
        Percentage points of step overshoot allowed above the design's (15).
    abort_angle_deg : float
        Peak attitude bound, the verification flight's abort (60°).
    design_overshoot_pct : dict
        Designed overshoot per axis; missing axes take the nominal draw's.
    height_lost_max_m : float
        Height the nominal vehicle (draw 0, the one the gains were designed for) may lose
        in the flight (2.5 m: a quarter of its 10 m, the share a campaign's excitation may
        lose before it is stopped, :data:`hexagcs.campaigns.amplitude.HEIGHT_LOSS_SHARE`).
        Gains under which it sinks further do not hold, whatever the draws do: its
        verification flies the same steps. The drawn vehicles' height lost is reported,
        not judged (a slow vehicle's slowed altitude hold loses metres under any design
        that tilts it as the steps ask).
    """

    min_share: float = 0.99
    overshoot_margin_pts: float = 15.0
    abort_angle_deg: float = 60.0
    design_overshoot_pct: Mapping[str, float] = field(default_factory=dict)
    height_lost_max_m: float = 2.5


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact binomial confidence interval of a rate of ``k`` events in ``n`` trials."""
    from scipy.stats import beta

    if n <= 0:
        return 0.0, 1.0
    a = (1.0 - confidence) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def reference_overshoot(rows: Sequence[Mapping[str, Any]], criteria: Criteria, axes) -> dict:
    """Overshoot per axis the draws are held to: the design's, else the nominal draw's."""
    nominal = next((r for r in rows if r["index"] == 0 and r.get("feasible")), None)
    out = {}
    for ax in axes:
        if ax in criteria.design_overshoot_pct:
            out[ax] = float(criteria.design_overshoot_pct[ax])
        elif nominal is not None and nominal.get(f"{ax}_overshoot_pct") is not None:
            out[ax] = float(nominal[f"{ax}_overshoot_pct"])
    return out


def judge(row: Mapping[str, Any], criteria: Criteria, reference: Mapping[str, float]) -> list:
    """Reasons why one flyable draw fails (empty: it passes)."""
    why = []
    if not row["stable"]:
        why.append("unstable")
    peak = row.get("peak_angle_deg")
    if peak is None or peak >= criteria.abort_angle_deg:
        why.append(f"peak angle {'∞' if peak is None else f'{peak:.0f}'}° ≥ abort bound")
    lost = row.get("height_lost_m")
    if row.get("index") == 0 and lost is not None and lost > criteria.height_lost_max_m:
        why.append(f"height lost {lost:.1f} m > {criteria.height_lost_max_m:g}")
    for ax, ref in reference.items():
        os_ = row.get(f"{ax}_overshoot_pct")
        if os_ is None or os_ > ref + criteria.overshoot_margin_pts:
            shown = "∞" if os_ is None else f"{os_:.0f}"
            why.append(f"{ax} overshoot {shown} % > {ref:.0f} + {criteria.overshoot_margin_pts:g}")
    return why


def _severity(row: Mapping[str, Any], reference: Mapping[str, float]) -> float:
    """Larger is worse: unstable first, then by peak angle and overshoot beyond the design."""
    peak = row.get("peak_angle_deg")
    score = 1e6 if not row["stable"] else 0.0
    score += 1e3 if peak is None else peak
    for ax, ref in reference.items():
        os_ = row.get(f"{ax}_overshoot_pct")
        score += 1e3 if os_ is None else max(0.0, os_ - ref)
    return score


def percentiles(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> dict[str, dict]:
    """Percentiles of each metric over the draws where it is finite."""
    out = {}
    for key in keys:
        vals = np.array([r[key] for r in rows if r.get(key) is not None], dtype=float)
        if vals.size:
            q = np.percentile(vals, PERCENTILES)
            out[key] = {f"p{p}": float(v) for p, v in zip(PERCENTILES, q, strict=True)}
            out[key]["n"] = int(vals.size)
    return out


def summarise(
    rows: Sequence[Mapping[str, Any]], criteria: Criteria, axes, worst: int = 5
) -> dict[str, Any]:
    """The verdict on a run's rows (sorted by index), JSON-ready."""
    flyable = [r for r in rows if r.get("feasible")]
    reference = reference_overshoot(rows, criteria, axes)
    failures = []
    for r in flyable:
        why = judge(r, criteria, reference)
        if why:
            failures.append((r, why))
    n, k = len(flyable), len(failures)
    unstable = sum(1 for r in flyable if not r["stable"])
    rate_lo, rate_hi = clopper_pearson(k, n)
    share = (n - k) / n if n else 0.0
    nominal_sinks = any(
        r["index"] == 0 and any(w.startswith("height lost") for w in why) for r, why in failures
    )
    keys = [f"{ax}_{m}" for ax in axes for m in ("overshoot_pct", "rise_s", "settling_s")]
    keys += [f"{ax}_doublet_peak" for ax in axes] + [f"{ax}_saturation_pct" for ax in axes]
    keys += ["peak_angle_deg", "hover_rms_angle_deg", "hover_rms_rate_dps", "drift_m"]
    keys += ["height_lost_m"]
    ranked = sorted(flyable, key=lambda r: -_severity(r, reference))[:worst]
    reasons = dict((r["index"], why) for r, why in failures)
    return {
        "draws": len(rows),
        "flyable": n,
        "not_flyable": [
            {"draw": r["draw"], "reason": r.get("reason", "")} for r in rows if not r["feasible"]
        ],
        "criteria": {
            "min_share": criteria.min_share,
            "overshoot_margin_pts": criteria.overshoot_margin_pts,
            "abort_angle_deg": criteria.abort_angle_deg,
            "height_lost_max_m": criteria.height_lost_max_m,
            "reference_overshoot_pct": reference,
            "reference_from": {
                ax: "design" if ax in criteria.design_overshoot_pct else "nominal draw"
                for ax in reference
            },
        },
        "failures": k,
        "failure_rate": k / n if n else math.nan,
        "failure_rate_ci": [rate_lo, rate_hi],
        "confidence": CONFIDENCE,
        "unstable": unstable,
        "unstable_rate_ci": list(clopper_pearson(unstable, n)),
        "pass_share": share,
        "holds": bool(n > 0 and share >= criteria.min_share and not nominal_sinks),
        "nominal_sinks": nominal_sinks,
        "percentiles": percentiles(flyable, keys),
        "worst": [
            {
                "draw": r["draw"],
                "stable": r["stable"],
                "peak_angle_deg": r.get("peak_angle_deg"),
                **{f"{ax}_overshoot_pct": r.get(f"{ax}_overshoot_pct") for ax in axes},
                "why": reasons.get(r["index"], []),
                "values": r.get("values", {}),
            }
            for r in ranked
        ],
    }
