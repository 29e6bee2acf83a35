"""Set-point weights of a two-degree-of-freedom PID, chosen after the poles.

A PID on the error puts its zeros (KD s² + KP s + KI) in the reference path: around a rate
plant with a slow unstable pole every dominant-pole design of (6.3) overshoots 15-21 % by
them, whatever λ promises. With set-point weights (§7.2's derivative on the measurement,
and its proportional counterpart)

    u = KP·(b·r − y) + KI·∫(r − y) + KD·d/dt(c·r − y)

the loop the measurement sees is the same PID, so the closed-loop poles, the margins and
the rejection of disturbances stay as designed, while the reference sees
C_r = b·KP + KI/s + c·KD·s and its zeros move (:func:`hexagcs.tune.dominant_poles.weighted`).
The integral still acts on the error: the step settles on its target.

:func:`choose_weights` picks b and c for a design whose gains are fixed: the step as the
discrete controller flies it against the plant is linear in the weights (limits
inactive), so three flown steps give it for every weight on a grid; of the weights whose
step keeps the overshoot target, those with the fastest rise are taken, and the choice is
flown once more to confirm it. :func:`with_setpoint_weights` gives an axis's tune those
weights, its controller, design and checks with them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hexagcs.autopilots.loops import loop_model
from hexagcs.tune.analysis import step_horizon, step_metrics
from hexagcs.tune.controllers.base import RateController, simulate_step
from hexagcs.tune.plant import Plant

#: The weights tried, each from 1 down to 0.
WEIGHT_GRID = tuple(round(1.0 - i / 20, 2) for i in range(21))
#: A choice is flown again; if its step overshoots more than the target by this (points),
#: the next fastest that promises less is tried, at most :data:`CONFIRM_TRIES` times.
CONFIRM_SLACK_PCT = 0.5
CONFIRM_TRIES = 4
#: Rises within this share of the fastest count as equally fast.
RISE_TIE = 0.02
#: Longest rise the weights may cost, times the step's at weights 1. A model calmer or
#: livelier than the vehicle asks the weights for more than the vehicle needs: on a yaw
#: model that predicted 131 % where the vehicle flew 9 %, weights that brought the model's
#: step to 5 % left the vehicle's creeping below 90 % of its target for the whole step.
RISE_MAX_RATIO = 1.5


@dataclass(frozen=True)
class SetpointTarget:
    """What a profile's set-point weights are chosen for: their names (options of its
    controller, e.g. ``("spp", "spw")``) and the rate step's overshoot target (%)."""

    names: tuple[str, ...]
    overshoot_pct: float


@dataclass
class WeightChoice:
    """The weights chosen for one design, the step they fly and why."""

    weights: dict[str, float]
    overshoot_pct: float
    rise_s: float
    unweighted_overshoot_pct: float
    unweighted_rise_s: float
    target_pct: float
    why: str
    reached: bool = True
    tried: int = field(default=0)

    def as_dict(self) -> dict[str, Any]:
        return {
            "weights": dict(self.weights),
            "target_overshoot_pct": self.target_pct,
            "overshoot_pct": self.overshoot_pct,
            "rise_s": self.rise_s,
            "unweighted_overshoot_pct": self.unweighted_overshoot_pct,
            "unweighted_rise_s": self.unweighted_rise_s,
            "reached": self.reached,
            "why": self.why,
        }


def _fly(plant: Plant, ctl: RateController, loop, duration: float) -> tuple[np.ndarray, np.ndarray]:
    t, y, _ = simulate_step(plant, ctl, loop.step, duration, loop.sim_rate_hz)
    return t, y / loop.step


def _metrics(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    m = step_metrics(t, y, 1.0)
    return m.overshoot_pct, m.rise_s


def choose_weights(
    design,
    ctl: RateController,
    plant: Plant,
    loop,
    target: SetpointTarget,
) -> WeightChoice:
    """The set-point weights (``target.names``) of ``ctl`` whose step, flown against
    ``plant`` as :func:`hexagcs.tune.checks.simulate_onboard` flies it, keeps
    ``target.overshoot_pct`` with the fastest rise (10-90 %); all 1 where the step keeps it
    already; the least overshoot the weights reach, said so, where none keeps it. No weights
    whose step rises more than :data:`RISE_MAX_RATIO` times slower than at weights 1 are
    taken.

    The step is linear in each weight: y(w) = y₁ − Σ (1 − wᵢ)(y₁ − yᵢ₀), with y₁ the step at
    all weights 1 and yᵢ₀ the one with weight i at 0, so len(names) + 1 flights give every
    weight on :data:`WEIGHT_GRID`; the choice is flown to confirm it (the output and
    integrator limits are not linear).
    """
    model = loop_model(ctl.autopilot)
    names = tuple(target.names)
    ones = {n: 1.0 for n in names}
    duration = step_horizon(design)
    t, y1 = _fly(plant, model.weighted(ctl, ones), loop, duration)
    os1, rise1 = _metrics(t, y1)
    base = dict(
        unweighted_overshoot_pct=os1, unweighted_rise_s=rise1, target_pct=target.overshoot_pct
    )
    if os1 <= target.overshoot_pct or not np.all(np.isfinite(y1)):
        why = (
            f"weights kept at 1: the step overshoots {os1:.1f} % ≤ {target.overshoot_pct:g} % without them"
            if np.all(np.isfinite(y1))
            else "weights kept at 1: the step diverges"
        )
        return WeightChoice(ones, os1, rise1, why=why, **base)
    parts = []
    for n in names:
        _, y0 = _fly(plant, model.weighted(ctl, {**ones, n: 0.0}), loop, duration)
        parts.append(y1 - y0)  # what weight n adds to the step, per unit
    combos = list(itertools.product(WEIGHT_GRID, repeat=len(names)))
    scored = []
    for w in combos:
        y = y1 - sum((1.0 - wi) * p for wi, p in zip(w, parts, strict=True))
        os, rise = _metrics(t, y)
        if math.isfinite(rise) and rise <= RISE_MAX_RATIO * rise1:
            scored.append((os, rise, w))
    ok = [s for s in scored if s[0] <= target.overshoot_pct]
    if ok:
        # Weights nearer 1 where they cost under RISE_TIE of the fastest rise: a weight that
        # barely changes the step (the derivative's on a slow axis) is left as it flies.
        fastest = min(s[1] for s in ok)
        ok.sort(key=lambda s: (s[1] > fastest * (1 + RISE_TIE), -sum(s[2]), s[1]))
    tried = 0
    for _, _, w in ok[:CONFIRM_TRIES]:
        tried += 1
        weights = dict(zip(names, map(float, w), strict=True))
        tt, y = _fly(plant, model.weighted(ctl, weights), loop, duration)
        os, rise = _metrics(tt, y)
        if os <= target.overshoot_pct + CONFIRM_SLACK_PCT:
            text = ", ".join(f"{n} {v:g}" for n, v in weights.items())
            why = (
                f"{text}: the step overshoots {os:.1f} % (≤ {target.overshoot_pct:g} %) instead of "
                f"{os1:.1f} % at weights 1, the fastest rise of the weights that keep it "
                f"({rise * 1000:.0f} ms against {rise1 * 1000:.0f} ms); the poles, margins and "
                "disturbance rejection are the design's"
            )
            return WeightChoice(weights, os, rise, why=why, tried=tried, **base)
    if not scored:
        return WeightChoice(
            ones, os1, rise1, why="weights kept at 1: no weighted step rises", reached=False, **base
        )
    os_min, _, w = min(scored, key=lambda s: (s[0], s[1]))
    weights = dict(zip(names, map(float, w), strict=True))
    tt, y = _fly(plant, model.weighted(ctl, weights), loop, duration)
    os, rise = _metrics(tt, y)
    text = ", ".join(f"{n} {v:g}" for n, v in weights.items())
    why = (
        f"{text}: no weights keep {target.overshoot_pct:g} % with a rise at most "
        f"{RISE_MAX_RATIO:g}x the unweighted one; these overshoot least within it ({os:.1f} % "
        f"against {os1:.1f} % at weights 1, rise {rise * 1000:.0f} ms against {rise1 * 1000:.0f})"
    )
    return WeightChoice(weights, os, rise, why=why, reached=False, tried=tried + 1, **base)


def with_setpoint_weights(tu, loop, target: SetpointTarget | None):
    """``tu`` (an :class:`hexagcs.tune.design.AxisTune` with a design) flown with the
    set-point weights :func:`choose_weights` picks for ``target``: its controller, the
    design's reference path (:func:`hexagcs.tune.dominant_poles.weighted`), its checks and
    parameters with them, and ``tu.setpoint`` saying which and why. Unchanged without a
    target, a design or a controller."""
    from hexagcs.continuous import as_continuous
    from hexagcs.tune.design import result_of
    from hexagcs.tune.dominant_poles import weighted

    if target is None or not target.names or tu.design is None or tu.controller is None:
        return tu
    plant = as_continuous(tu.plant)
    choice = choose_weights(tu.design, tu.controller, plant, loop, target)
    if all(v == 1.0 for v in choice.weights.values()) and all(
        getattr(tu.controller, n, 1.0) == 1.0 for n in choice.weights
    ):
        tu.setpoint = choice.as_dict()
        return tu
    model = loop_model(tu.controller.autopilot)
    ctl = model.weighted(tu.controller, choice.weights)
    d = weighted(tu.design, **{n: choice.weights[n] for n in ("spp", "spw") if n in choice.weights})
    new = result_of(tu.axis, d, loop, lambda _: ctl, plant)
    # the checks' warnings are those of the weighted step now; the choices' stay
    old_checks = set(tu.check.warnings) if tu.check is not None else set()
    tu.warnings = [w for w in tu.warnings if w not in old_checks] + [
        w for w in new.warnings if w not in tu.warnings
    ]
    tu.params.update(new.params)
    tu.designed, tu.flown, tu.margins = new.designed, new.flown, new.margins
    tu.design, tu.check, tu.controller, tu.closed_loop = new.design, new.check, ctl, new.closed_loop
    tu.setpoint = choice.as_dict()
    return tu


def setpoint_target(profile: Any) -> SetpointTarget | None:
    """The profile's set-point weights and their overshoot target, None where it has none."""
    names: Sequence[str] = getattr(profile, "setpoint_weights", ())
    if not names:
        return None
    return SetpointTarget(tuple(names), float(profile.setpoint_overshoot_pct))


def weights_line(setpoint: Mapping[str, Any]) -> str:
    """One line for the report: the weights chosen and why."""
    return f"set-point weights: {setpoint.get('why', '')}"
