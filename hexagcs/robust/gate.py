"""The robust check as autotune's last gate before upload.

Designs that passed the reality checks on their model are flown on ``GATE_SAMPLES`` drawn
vehicles (:mod:`hexagcs.robust`). If they do not hold, the axes the failures point at get
their next design: a slower dominant pole on the same model first, then the other models
(``retune``); an axis with nothing left that holds keeps the gains on the vehicle. Every
attempt is recorded, with what was checked and why a design was dropped, for the summary
and the report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hexagcs.robust.summary import Criteria

GATE_SAMPLES = 200
GATE_SEED = 20_24
MAX_ATTEMPTS = 6


@dataclass
class GateRecord:
    """What the gate checked and decided."""

    samples: int
    seed: int
    criteria: dict[str, Any]
    attempts: list[dict[str, Any]] = field(default_factory=list)
    holds: bool = False
    dropped_axes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _omega(tu) -> float:
    return abs(complex(tu.lam)) if tu.lam is not None else math.inf


def blamed_axes(rows, criteria: Criteria, reference: Mapping[str, float], tuned) -> list[str]:
    """The tuned axes the failing draws point at.

    An overshoot failure names its axis. A draw that failed only on stability or peak
    attitude is put on the tuned axis whose step overshot most beyond its reference in that
    draw (where the loop rang hardest); with no overshoot to go by, on every tuned axis.
    """
    from hexagcs.robust.summary import judge

    out: set[str] = set()
    for row in rows:
        if not row.get("feasible"):
            continue
        why = judge(row, criteria, reference)
        if not why:
            continue
        named = {ax for ax in tuned if any(w.startswith(f"{ax} overshoot") for w in why)}
        if named:
            out |= named
            continue
        excess = {}
        for ax in tuned:
            os_ = row.get(f"{ax}_overshoot_pct")
            excess[ax] = math.inf if os_ is None else os_ - reference.get(ax, 0.0)
        finite = {ax: v for ax, v in excess.items() if math.isfinite(v)}
        out |= {max(finite, key=finite.get)} if len(finite) == len(tuned) else set(tuned)
    return [ax for ax in tuned if ax in out]


def robust_gate(
    tunes: dict[str, Any],
    base_params: Mapping[str, float],
    retune: Callable[[str, float], Any],
    samples: int = GATE_SAMPLES,
    seed: int = GATE_SEED,
    criteria: Criteria | None = None,
    jobs: int | None = None,
) -> GateRecord:
    """Check ``tunes`` (axis → :class:`hexagcs.tune.autotune.AxisTune`) on drawn vehicles
    and replace the designs that fail, in place; returns the record of what happened.

    ``retune(axis, omega_max)`` gives the next design of an axis with dominant poles slower
    than ``omega_max`` (an AxisTune without params when there is none).
    """
    from hexagcs.robust.cli import check_gains
    from hexagcs.robust.gains import GainsUnderTest
    from hexagcs.tune.autotune import AxisTune

    crit = criteria or Criteria()
    record = GateRecord(
        samples=samples,
        seed=seed,
        criteria={
            "min_share": crit.min_share,
            "overshoot_margin_pts": crit.overshoot_margin_pts,
            "abort_angle_deg": crit.abort_angle_deg,
            "spread": "the default of docs/robust.md",
        },
    )
    for _ in range(MAX_ATTEMPTS):
        tuned = [ax for ax, tu in tunes.items() if tu.params]
        if not tuned:
            record.holds = True  # nothing new goes up: the vehicle's own gains stay
            return record
        gains = {k: v for ax in tuned for k, v in tunes[ax].params.items()}
        design = {ax: float(tunes[ax].designed.get("overshoot_pct", 0.0)) for ax in tuned}
        target = GainsUnderTest("autotune design", {**base_params, **gains}, design, tuple(tuned))
        c = Criteria(crit.min_share, crit.overshoot_margin_pts, crit.abort_angle_deg, design)
        rows, summary = check_gains(target, samples, None, seed, jobs=jobs, criteria=c)
        attempt = {
            "axes": {
                ax: {
                    "lam": None
                    if tunes[ax].lam is None
                    else [tunes[ax].lam.real, tunes[ax].lam.imag],
                    "designed_overshoot_pct": design[ax],
                    "params": tunes[ax].params,
                }
                for ax in tuned
            },
            "holds": summary["holds"],
            "pass_share": summary["pass_share"],
            "failure_rate_ci": summary["failure_rate_ci"],
            "unstable": summary["unstable"],
            "worst": [{"draw": w["draw"], "why": w["why"]} for w in summary["worst"][:3]],
        }
        record.attempts.append(attempt)
        if summary["holds"]:
            record.holds = True
            return record
        ref = summary["criteria"]["reference_overshoot_pct"]
        blamed = blamed_axes(rows, c, ref, tuned)
        attempt["dropped"] = {}
        for ax in blamed:
            old = tunes[ax]
            why = (
                f"robust check: {summary['pass_share'] * 100:.1f} % of {summary['flyable']} "
                f"drawn vehicles passed (wanted {crit.min_share * 100:g} %)"
            )
            attempt["dropped"][ax] = why
            new = retune(ax, _omega(old) * (1.0 - 1e-9))
            note = (
                f"design λ = {old.lam.real:.3g}{old.lam.imag:+.3g}j dropped before upload: {why}"
                if old.lam is not None
                else f"design dropped before upload: {why}"
            )
            if new is not None and new.params:
                new.warnings.insert(0, note)
                tunes[ax] = new
            else:
                record.dropped_axes.append(ax)
                tunes[ax] = AxisTune(
                    ax,
                    old.model,
                    warnings=[
                        note,
                        "not tuned: no slower design held; the gains on the vehicle stay",
                    ],
                )
    # Out of attempts: what is left does not hold; nothing of it goes up.
    for ax, tu in list(tunes.items()):
        if tu.params:
            record.dropped_axes.append(ax)
            tunes[ax] = AxisTune(
                ax,
                tu.model,
                warnings=[
                    f"not tuned: no design held the robust check in {MAX_ATTEMPTS} attempts; "
                    "the gains on the vehicle stay"
                ],
            )
    return record
