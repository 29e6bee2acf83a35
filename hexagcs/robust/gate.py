"""The robust check as autotune's last gate before upload.

Designs that passed the reality checks on their model are flown on ``GATE_SAMPLES`` drawn
vehicles (:mod:`hexagcs.robust`). If they do not hold, each axis the failures point at
gets its next design, chosen by how it flies on drawn vehicles rather than by being
slower: the fallback designs of the axis (each pole pair of the grid, model by model in
the order of their fit; ``candidates``) are flown on ``SCREEN_SAMPLES`` other drawn
vehicles with the rest of the gains, and tried in the order of their share passing, the
faster first among equals. Only those that passed every screened draw and then the
reality checks on their model (``confirm``) are tried; the next model is screened when
one has nothing left. An axis with none keeps the gains on the vehicle.

Why not simply slower: the robust flight flies the whole vehicle, the angle loops
(ATC_ANG_*_P, 4/s by default) and the position hold on top of the rate loop. A rate loop
slowed towards the angle loop's bandwidth no longer lets the cascade stand apart, and the
vehicle rocks and diverges: on the smoke campaign's roll model the designs at
ω₀ = 3 rad/s held on every draw, at 2 rad/s (ζ = 0.7) 18 % went unstable, at 1.5 and 1
rad/s nearly all, while each also overshot less. Every attempt is recorded, with what
was checked, the screen and why a design was dropped, for the summary and the report.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from hexagcs.robust.summary import Criteria

GATE_SAMPLES = 200
GATE_SEED = 20_24
MAX_ATTEMPTS = 6
SCREEN_SAMPLES = 24  # drawn vehicles each fallback design is screened on
SCREEN_SEED_OFFSET = 1  # the screen draws other vehicles than the check it feeds


@dataclass
class GateRecord:
    """What the gate checked and decided."""

    samples: int
    seed: int
    criteria: dict[str, Any]
    attempts: list[dict[str, Any]] = field(default_factory=list)
    holds: bool = False
    dropped_axes: list[str] = field(default_factory=list)
    screens: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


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


def _key(tu) -> tuple:
    lam = None if tu.lam is None else (round(tu.lam.real, 9), round(tu.lam.imag, 9))
    return (tu.model, lam, tu.m)


class OuterLoops:
    """The outer loop's parameters on each rate design the gate flies (``outer``: the angle
    P of :mod:`hexagcs.tune.angle_stage`), designed once per design and the rate parameters
    it flies with. The same poles (the same :func:`_key`) can fly two closed rate loops: a
    fallback design is screened with the set-point weights it was designed with and
    confirmed with the weights chosen for it (:func:`hexagcs.tune.pipeline.checked_fallback`),
    whose angle P is another (on thesis_sim's pitch fallback, SPP 0.75: 1.65/s where the
    unweighted loop carries 1.72/s)."""

    def __init__(self, outer: Callable[[Any], Mapping[str, float]] | None) -> None:
        self.outer = outer
        self._of: dict[tuple, dict[str, float]] = {}

    def gains(self, ax: str, tu) -> dict[str, float]:
        """The axis's rate gains with the outer loop designed on them."""
        if self.outer is None:
            return dict(tu.params)
        key = (ax, _key(tu), tuple(sorted(tu.params.items())))
        if key not in self._of:
            self._of[key] = dict(self.outer(tu))
        return {**tu.params, **self._of[key]}


def _lam(tu) -> list[float] | None:
    return None if tu.lam is None else [tu.lam.real, tu.lam.imag]


def failure_counts(rows, criteria: Criteria, reference: Mapping[str, float]) -> dict[str, int]:
    """How many flyable draws failed for each kind of reason (a draw counts once per kind:
    "unstable", "peak angle", "height lost", "AXIS overshoot")."""
    from hexagcs.robust.summary import judge

    out: dict[str, int] = {}
    for row in rows:
        if not row.get("feasible"):
            continue
        kinds = {" ".join(w.split(" ")[:2]) if w != "unstable" else w
                 for w in judge(row, criteria, reference)}  # fmt: skip
        for k in kinds:
            out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def _nominal_why(rows, criteria: Criteria, reference: Mapping[str, float]) -> list[str]:
    """Why the nominal vehicle (draw 0, the one the gains were designed for) failed."""
    from hexagcs.robust.summary import judge

    row = next((r for r in rows if r["index"] == 0 and r.get("feasible")), None)
    return [] if row is None else judge(row, criteria, reference)


def _why(summary, counts, crit: Criteria) -> str:
    parts = ", ".join(f"{k} {v}" for k, v in counts.items())
    return (
        f"robust check: {summary['pass_share'] * 100:.1f} % of {summary['flyable']} "
        f"drawn vehicles passed (wanted {crit.min_share * 100:g} %)"
        + (f"; failed: {parts}" if parts else "")
        + (
            f"; the nominal vehicle sank more than {crit.height_lost_max_m:g} m"
            if summary.get("nominal_sinks")
            else ""
        )
    )


def robust_gate(
    tunes: dict[str, Any],
    base_params: Mapping[str, float],
    candidates: Callable[[str], Iterable[list]],
    samples: int = GATE_SAMPLES,
    seed: int = GATE_SEED,
    criteria: Criteria | None = None,
    jobs: int | None = None,
    screen_samples: int = SCREEN_SAMPLES,
    confirm: Callable[[Any], tuple[Any, str]] | None = None,
    loop_model: Any = None,
    outer: Callable[[Any], Mapping[str, float]] | None = None,
) -> GateRecord:
    """Check ``tunes`` (axis → :class:`hexagcs.tune.autotune.AxisTune`) on drawn vehicles
    and replace the designs that fail, in place; returns the record of what happened.

    ``candidates(axis)`` gives the axis's fallback designs (AxisTunes with params) as
    groups in the order they are preferred, each group preferred-first
    (:func:`hexagcs.tune.pipeline.fallback_designs`: one group per model); a group is
    screened only when the ones before it have nothing left that passes. ``confirm(tu)``
    runs what the screen does not (the reality checks on the model,
    :func:`hexagcs.tune.pipeline.checked_fallback`) on a design about to be tried and
    returns it checked, or None and why not; by default every screened design is tried.
    ``loop_model`` is the loop model (:class:`hexagcs.autopilots.base.LoopModel`) that mapped
    the designs' gains to parameters, the campaign's profile's (default: the simulated
    vehicle's); one whose controller the drawn vehicles do not fly is refused (UsageError)
    before any flight. ``outer(tu)`` gives the parameters of the outer loop designed on an
    axis's rate design (the angle P of :mod:`hexagcs.tune.angle_stage`, uploaded with the
    rate gains): every draw flies them with it, so that the gains are judged as they will
    fly, not under the vehicle's own angle P, designed for another rate loop.
    """
    from hexagcs.robust.cli import check_gains
    from hexagcs.robust.gains import GainsUnderTest, flown_loop, simulated_loop
    from hexagcs.tune.autotune import AxisTune

    flown_loop(simulated_loop() if loop_model is None else loop_model, "robust gate")

    crit = criteria or Criteria()
    record = GateRecord(
        samples=samples,
        seed=seed,
        criteria={
            "min_share": crit.min_share,
            "overshoot_margin_pts": crit.overshoot_margin_pts,
            "abort_angle_deg": crit.abort_angle_deg,
            "height_lost_max_m": crit.height_lost_max_m,
            "spread": "the default of docs/robust.md",
            "screen_samples": screen_samples,
        },
    )
    tried: dict[str, set] = {ax: {_key(tu)} for ax, tu in tunes.items() if tu.params}
    queues: dict[str, list] = {}
    gains_of = OuterLoops(outer).gains

    def fly(tset: dict[str, Any], n: int, s: int):
        tuned = [ax for ax, tu in tset.items() if tu.params]
        gains = {k: v for ax in tuned for k, v in gains_of(ax, tset[ax]).items()}
        design = {ax: float(tset[ax].designed.get("overshoot_pct", 0.0)) for ax in tuned}
        target = GainsUnderTest("autotune design", {**base_params, **gains}, design, tuple(tuned))
        c = dataclasses.replace(crit, design_overshoot_pct=design)
        rows, summary = check_gains(target, n, None, s, jobs=jobs, criteria=c)
        ref = summary["criteria"]["reference_overshoot_pct"]
        return rows, summary, c, ref, tuned

    groups: dict[str, Iterator[list]] = {}

    def screen(ax: str, group: list) -> list:
        """The group's untried designs that passed every screened draw, best first."""
        ranked = []
        for order, cand in enumerate(group):
            if not cand.params or _key(cand) in tried[ax]:
                continue
            rows, summary, c, ref, _ = fly(
                {**tunes, ax: cand}, screen_samples, seed + SCREEN_SEED_OFFSET
            )
            ranked.append((summary["pass_share"], order, cand, failure_counts(rows, c, ref)))
        ranked.sort(key=lambda r: (-r[0], r[1]))
        entries = record.screens.setdefault(ax, [])
        passed = []
        for share, _, cand, counts in ranked:
            entry = {
                "model": cand.model,
                "lam": _lam(cand),
                "kp": cand.kp,
                "designed_overshoot_pct": cand.designed.get("overshoot_pct"),
                "pass_share": share,
                "failed": counts,
            }
            entries.append(entry)
            if share >= crit.min_share:
                passed.append((cand, entry))
        return passed

    def next_design(ax: str):
        """The axis's next design to hold to the full check, or None."""
        if ax not in groups:
            groups[ax] = iter(candidates(ax))
            queues[ax] = []
        while True:
            while queues[ax]:
                cand, entry = queues[ax].pop(0)
                tried[ax].add(_key(cand))
                if confirm is None:
                    return cand
                checked, why = confirm(cand)
                if checked is not None:
                    entry["tried"] = True
                    return checked
                entry["not_tried"] = why
            group = next(groups[ax], None)
            if group is None:
                return None
            queues[ax] = screen(ax, group)

    for _ in range(MAX_ATTEMPTS):
        if not any(tu.params for tu in tunes.values()):
            record.holds = True  # nothing new goes up: the vehicle's own gains stay
            return record
        rows, summary, c, ref, tuned = fly(tunes, samples, seed)
        counts = failure_counts(rows, c, ref)
        attempt = {
            "axes": {
                ax: {
                    "model": tunes[ax].model,
                    "lam": _lam(tunes[ax]),
                    "designed_overshoot_pct": c.design_overshoot_pct[ax],
                    "params": gains_of(ax, tunes[ax]),
                }
                for ax in tuned
            },
            "holds": summary["holds"],
            "pass_share": summary["pass_share"],
            "failure_rate_ci": summary["failure_rate_ci"],
            "unstable": summary["unstable"],
            "failed": counts,
            "nominal_fails": _nominal_why(rows, c, ref),
            "worst": [{"draw": w["draw"], "why": w["why"]} for w in summary["worst"][:3]],
        }
        record.attempts.append(attempt)
        if summary["holds"]:
            record.holds = True
            return record
        why = _why(summary, counts, crit)
        attempt["dropped"] = {}
        for ax in blamed_axes(rows, c, ref, tuned):
            old = tunes[ax]
            attempt["dropped"][ax] = why
            new = next_design(ax)
            note = (
                f"design λ = {old.lam.real:.3g}{old.lam.imag:+.3g}j on {old.model} dropped "
                f"before upload: {why}"
                if old.lam is not None
                else f"design dropped before upload: {why}"
            )
            if new is not None:
                new.warnings.insert(0, note)
                new.warnings.insert(
                    1,
                    f"chosen on the robust screen: {len(record.screens[ax])} fallback designs "
                    f"flown on {screen_samples} other drawn vehicles each; this one passed on "
                    "all of them and the checks on its model",
                )
                tunes[ax] = new
            else:
                record.dropped_axes.append(ax)
                shares = [e["pass_share"] for e in record.screens.get(ax, [])]
                best_text = f"best {max(shares) * 100:.0f} %" if shares else "no candidates"
                tunes[ax] = AxisTune(
                    ax,
                    old.model,
                    warnings=[
                        note,
                        "not tuned: no fallback design passed every draw of the robust screen "
                        f"and the checks on its model ({best_text} of the draws); the gains on "
                        "the vehicle stay",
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
