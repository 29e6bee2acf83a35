"""What gains must pass before they leave hexagcs, for ``hexagcs tune`` and autotune alike.

Autotune never designs on a model below :data:`hexagcs.tune.pipeline.MIN_FIT_PCT`, never
keeps a design with KP ≤ 0 or a gain the autopilot refuses (sign and documented range,
``RateController.refusals``), and flies the step of every design before it goes up. The
same three gates stand here for a design made by hand: a model that explains nothing of
its data proves nothing by its checks (§5.4: the thesis judged its models by their fit to
validation data), a negative or zero gain turns the loop around or off, and a step that
never rises is a loop that does not follow its target.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hexagcs.tune.analysis import StepMetrics


def model_fit(path: str | Path | None) -> float | None:
    """The validation simulation fit (%) a model file records, None when it has none (or
    no file: a plant typed in with ``--num``/``--den``)."""
    if path is None:
        return None
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    fit = doc.get("fit_sim") if isinstance(doc, dict) else None
    return float(fit) if isinstance(fit, int | float) else None


def fit_gate(fit: float | None) -> list[str]:
    """Refusal when the model fits its validation data under the minimum autotune keeps."""
    from hexagcs.tune.pipeline import MIN_FIT_PCT

    if fit is None or (math.isfinite(fit) and fit >= MIN_FIT_PCT):
        return []
    return [
        f"the model fits its validation data to {fit:.1f} % (< {MIN_FIT_PCT:g} %, the least "
        "autotune designs on): it does not describe the vehicle, so every check on it "
        "proves nothing and the gains may not fly. Identify again from a flight with "
        "more excitation on this axis (a chirp over 0.25-6 Hz: hexagcs campaign run), or "
        "from another stretch of the log (hexagcs ident --window)"
    ]


def gain_gate(kp: float, refusals: list[str]) -> list[str]:
    """Refusals for a non-positive KP and for each value the autopilot refuses."""
    out = []
    if not kp > 0.0:
        out.append(
            f"KP = {kp:.4g}: a rate loop without a positive P does not correct the rate "
            "(the design placed the poles with the other gains alone); choose a slower "
            "pole (--pole) or a smaller m, or leave --pole out to let hexagcs choose"
        )
    out += [
        f"{r}: the autopilot refuses it or flies it turned around; choose another pole "
        "(--pole) or leave --pole out"
        for r in refusals
    ]
    return out


def step_gate(flown: StepMetrics) -> list[str]:
    """Refusal when the step as flown never rises to 90 % of its target."""
    if math.isfinite(flown.rise_s) and flown.rise_s > 0.0:
        return []
    return [
        "the step as flown never rises to 90 % of the target: the loop will not follow "
        "the stick; choose a faster or better damped pole (--pole), or another model"
    ]
