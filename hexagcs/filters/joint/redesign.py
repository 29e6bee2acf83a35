"""The gains designed again for the chosen filters: the identified plant with the filters'
change of lag at the crossover as a change of its delay, so that the pole placement, the
margins and the flown step all see it. Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any


def shifted(axis: str, model: Any, delay_s: float) -> tuple[Any, list[str]]:
    """``model`` with its delay changed by ``delay_s`` (the filters' lag at the crossover),
    and a note where that would make it negative (then none: conservative)."""
    from hexagcs.continuous import ContinuousModel

    notes = []
    c = model.continuous
    new_delay = float(c.delay) + delay_s
    if new_delay < 0:
        notes.append(f"{axis}: the filters remove {-delay_s * 1e3:.1f} ms of lag, more than the "
                     f"model's delay ({c.delay * 1e3:.1f} ms): designed with none (conservative)")  # fmt: skip
        new_delay = 0.0
    return replace(model, continuous=ContinuousModel(c.num, c.den, new_delay)), notes


def redesign(axis: str, model: Any, delay_s: float, how: Mapping[str, Any], loop: Any,
             fltd_hz: float | None, lam: complex | None = None,
             m: float | None = None, kp_step: float | None = None,
             ) -> tuple[Any, list[str]]:  # fmt: skip
    """The gains designed again on ``model`` with its delay changed by ``delay_s`` (the
    filters' lag) and the D-term low-pass held at ``fltd_hz`` (None: as the loop model
    chooses), at the pole pair ``lam`` with dominance ``m`` where given (the trade's
    choice), KP at ``kp_step`` times the −mα rule's smallest along its root locus. Returns
    the AxisTune (checked against that plant) and notes."""
    from hexagcs.tune.pipeline import DEFAULT_M, tune_from_models

    m2, notes = shifted(axis, model, delay_s)
    settings = dict(how.get("settings") or {})
    if fltd_hz is not None:
        settings["fltd_hz"] = fltd_hz
        settings["fltd_fixed"] = 1.0
    if kp_step is not None:
        settings["kp_step"] = kp_step
    tu, _ = tune_from_models(
        axis, [m2], m2, loop, autopilot=how.get("autopilot"), settings=settings,
        overshoot_max=how.get("overshoot_max", math.inf), setpoint=how.get("setpoint"),
        lam=lam, m=DEFAULT_M if m is None else m,
    )  # fmt: skip
    return tu, notes
