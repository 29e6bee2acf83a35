"""The dominant pole pair for ``hexagcs tune`` when none is given: chosen as autotune does.

Autotune takes the fastest pair of its grid (the loop model's ``omega_grid``, damping
0.7 and 0.9) whose loop as flown keeps a phase margin of
:data:`~hexagcs.tune.pipeline.PM_WANTED` and whose flown step stays within
:data:`~hexagcs.tune.pipeline.STEP_TOLERANCE` points of the designed one
(:func:`~hexagcs.tune.pipeline.tune_axis`). The thesis chose its poles by hand and its
gains could not fly (§6.3.4); a pole pair typed in without knowing the plant fails the
−mα rule as often as not.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from hexagcs.errors import RefusedError
from hexagcs.tune.checks import OnboardLoop
from hexagcs.tune.plant import Plant


def choose_pole(
    axis: str,
    plant: Plant,
    loop: OnboardLoop,
    m: float,
    autopilot: str,
    settings: Mapping[str, float],
):
    """The tune of ``plant`` at the pole pair autotune would choose, and one line saying
    why that pair.

    Raises
    ------
    RefusedError
        When no pair of the grid gives gains the autopilot accepts.
    """
    from hexagcs.autopilots.loops import loop_model
    from hexagcs.tune.pipeline import PM_WANTED, STEP_TOLERANCE, tune_axis

    tu = tune_axis(axis, plant, loop, m, autopilot=autopilot, settings=settings)
    if tu.design is None:
        why = "; ".join(tu.warnings) or "no design"
        raise RefusedError(
            f"no pole pair of the grid gives a design with m = {m:g}: {why}; try a smaller "
            "--m, or give --pole"
        )
    lam = tu.lam
    w0 = abs(lam)
    grid = loop_model(autopilot or loop.autopilot).omega_grid
    pm = tu.margins.get("flown_pm_deg", math.nan)
    gap = abs(tu.flown["overshoot_pct"] - tu.designed["overshoot_pct"])
    faster = [w for w in grid if w > w0 + 1e-9]
    kept = pm >= PM_WANTED and gap <= STEP_TOLERANCE
    why = (
        f"pole chosen as autotune does: λ = {lam.real:.3g}{lam.imag:+.3g}j "
        f"(ω0 {w0:.3g} rad/s, ζ {-lam.real / w0:.2g}), "
        + (
            f"the fastest of the grid ({grid[0]:g} … {grid[-1]:g} rad/s) whose loop as "
            f"flown keeps PM {pm:.0f}° ≥ {PM_WANTED:g}° and a flown step {gap:.1f} points "
            f"from the designed one (≤ {STEP_TOLERANCE:g})"
            if kept
            else f"the best the grid offers, though its loop as flown keeps PM {pm:.0f}° "
            f"and a flown step {gap:.1f} points from the design (wanted ≥ {PM_WANTED:g}° "
            f"and ≤ {STEP_TOLERANCE:g})"
        )
        + (f"; {len(faster)} faster pairs failed that" if faster and kept else "")
    )
    return tu, why
