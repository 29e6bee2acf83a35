"""What the design promised against what flew, and what each warning means for the flight.

The verification flight's step is compared with the designed one on the goals hexagcs
holds itself to: the verified overshoot within :data:`OVERSHOOT_GAP_PTS` points of the
designed one and the rise within :data:`RISE_SHARE` of it. The thesis's gains, tuned on a
model, could not fly (§6.3.4): a flight that differs from its design says the model or the
loop as modelled is not the vehicle, and the verdict says which way to look.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

#: Largest |verified − designed overshoot| (percentage points) that counts as flown as
#: designed.
OVERSHOOT_GAP_PTS = 5.0
#: Largest |verified / designed rise − 1| that counts as flown as designed.
RISE_SHARE = 0.15


def design_response(
    closed_loop: Mapping[str, Any], t: np.ndarray, ref: np.ndarray, start: float = 0.0
) -> np.ndarray:
    """The designed closed loop Gc(s) of (6.3) (``{"num", "den"}``) driven by the logged
    reference ``ref`` (held between the samples of ``t``, uniformly spaced), from rest at
    the rate ``start`` (the vehicle's before the reference moved)."""
    from scipy import signal as sps

    from hexagcs.ident.d2c import c2d_zoh

    b, f = c2d_zoh(closed_loop["num"], closed_loop["den"], 0.0, float(t[1] - t[0]))
    return sps.lfilter(b, f, np.asarray(ref, dtype=float) - start) + start


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def design_vs_flight(
    designed: Mapping[str, Any],
    verified: Mapping[str, Any],
    predicted: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Designed and verified overshoot (%) and rise (s), their gaps, whether they keep the
    goals, and a verdict that says what a difference means and what to do.

    Like with like: the flight is judged against the step the tuner predicted for the
    verification (``predicted``: the gains' discrete controller against the identified
    model, driven the way the vehicle's verification drives its rate loop, measured as
    the flight is; :func:`hexagcs.tune.autotune.predicted_step`). Without it, against the
    design flown on the target the rate loop was given (``designed_on_target_*`` of the
    verification), and without that against the design's own step. ``designed`` in the
    result is the figure judged against, ``judged_against`` says which it is, and the
    design's own step Gc(s) of (6.3) stays under ``design_step``."""
    d_os, v_os = _num(designed.get("overshoot_pct")), _num(verified.get("overshoot_pct"))
    d_rise, v_rise = _num(designed.get("rise_s")), _num(verified.get("rise_s"))
    out: dict[str, Any] = {
        "design_step": {"overshoot_pct": d_os, "rise_s": d_rise},
        "verified": {"overshoot_pct": v_os, "rise_s": v_rise},
        "goals": {"overshoot_gap_pts": OVERSHOOT_GAP_PTS, "rise_share": RISE_SHARE},
        "judged_against": "design_step",
    }
    t_os = _num(verified.get("designed_on_target_overshoot_pct"))
    t_rise = _num(verified.get("designed_on_target_rise_s"))
    if t_os is not None and t_rise:
        out["designed_on_flown_target"] = {"overshoot_pct": t_os, "rise_s": t_rise}
        d_os, d_rise = t_os, t_rise
        out["judged_against"] = "designed_on_flown_target"
    p_os = _num((predicted or {}).get("overshoot_pct"))
    p_rise = _num((predicted or {}).get("rise_s"))
    if p_os is not None and p_rise:
        out["predicted"] = {"overshoot_pct": p_os, "rise_s": p_rise}
        d_os, d_rise = p_os, p_rise
        out["judged_against"] = "predicted"
    out["designed"] = {"overshoot_pct": d_os, "rise_s": d_rise}
    if None in (d_os, v_os, d_rise, v_rise) or not d_rise:
        out.update(overshoot_gap_pts=None, rise_ratio=None, as_designed=None)
        out["verdict"] = "not verified: no step was flown or measured on this axis"
        return out
    gap = v_os - d_os
    ratio = v_rise / d_rise
    os_ok = abs(gap) <= OVERSHOOT_GAP_PTS
    rise_ok = abs(ratio - 1.0) <= RISE_SHARE
    out.update(overshoot_gap_pts=gap, rise_ratio=ratio, as_designed=os_ok and rise_ok)
    parts = []
    if not os_ok:
        more = gap > 0
        parts.append(
            f"it overshoots {abs(gap):.1f} points {'more' if more else 'less'} than designed"
            + (
                ": the loop as flown has less phase margin than the model says; a slower "
                "pole pair keeps more of it (hexagcs tune models/AXIS.json --pole), or the "
                "model misses lag the vehicle has (fly a campaign to a higher frequency)"
                if more
                else ": the vehicle is better damped than the model; the design is safe"
            )
        )
    if not rise_ok:
        faster = ratio < 1.0
        parts.append(
            f"it rises in {ratio:.2f} times the designed time ("
            + (
                "faster: the model has more lag or less gain than the vehicle at the "
                "crossover, or the design model leaves out slow dynamics that help the "
                "start of the step"
                if faster
                else "slower: the output saturates or the model has more gain than the "
                "vehicle; a smaller step or a slower pole pair flies as designed"
            )
            + ")"
        )
    out["verdict"] = (
        f"flown as designed (overshoot {gap:+.1f} points, rise ×{ratio:.2f})"
        if not parts
        else "the flight differs from the design: " + "; ".join(parts)
    )
    return out


_FALLBACK = re.compile(
    r"^designed on (?P<used>.+?) with m = .*?: the best model \((?P<best>.+?)\) with m"
)


def advise(warning: str) -> str:
    """``warning`` with what it means for the flight and what to do, where the check that
    wrote it did not say (a warning that already says it comes back as it is)."""
    m = _FALLBACK.match(warning)
    if m:
        return (
            f"{warning}. The gains come from {m['used']}, a model that fits the data worse "
            f"than {m['best']}: the flight may differ from the design (see the verdict). "
            f"To design on {m['best']}, give it a slower pole pair or a smaller m "
            f"(hexagcs tune models/AXIS.json --m 2), or fly a campaign that excites the "
            f"axis longer below 1 Hz so its slow poles are identified better"
        )
    return warning


def doublet_text(fit_pct: Any) -> str:
    """The doublet's design fit in words: 100 % is the design's prediction exactly, 0 %
    no better than the flown rate's mean."""
    fit = _num(fit_pct)
    if fit is None:
        return "doublet not scored against the design"
    if fit >= 80.0:
        return f"doublet as designed ({fit:.0f} % fit to the design's prediction)"
    return (
        f"doublet {fit:.0f} % fit to the design's prediction (100 % = as designed, ≤ 0 = "
        "no better than its mean): the rate between the pulses does not follow the "
        "design; see the verdict on the step, and fly the doublet smaller if the output "
        "saturated"
    )
