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
    controller, e.g. ``("spp", "spw")``) and the rate step's overshoot target (%).

    ``output_share``: where given, the share of the output limit the vehicle still
    delivers in a step (its profile's ``verify_output_share``). The weights are then
    chosen on the verification's step, of the size
    :func:`hexagcs.tune.linear_step.linear_step_deg_s` picks for the design (the largest
    that stays linear with the output held to that share). None: on a step of the
    loop's size. Either is flown with the controller's own limits."""

    names: tuple[str, ...]
    overshoot_pct: float
    output_share: float | None = None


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
    #: The verification's step the weights were chosen on (deg/s) and whether it flies
    #: as the linear loop (None: the loop's own step, not checked).
    step_deg_s: float | None = None
    linear: bool | None = None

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
            **(
                {"step_deg_s": self.step_deg_s, "linear_step": self.linear}
                if self.step_deg_s is not None
                else {}
            ),
        }


def _fly(
    plant: Plant, ctl: RateController, loop, duration: float, amplitude: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    step = loop.step if amplitude is None else amplitude
    t, y, _ = simulate_step(plant, ctl, step, duration, loop.sim_rate_hz)
    return t, y / step


def _metrics(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    m = step_metrics(t, y, 1.0)
    return m.overshoot_pct, m.rise_s


#: Confirmation flights of a choice whose step is not linear (the superposition that
#: ranks the weights is then only near): more of the ranked weights are flown.
CONFIRM_TRIES_LIMITED = 8
#: A step for the choice is flown this many times its linear rise at most (and never
#: longer than the design's settling horizon): the verification holds it about three
#: rises, and its peak and rise come well before.
CHOICE_RISES = 6.0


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
    taken, neither by the ranking nor by the flight that confirms it.

    With ``target.output_share`` the step is the verification's (:class:`SetpointTarget`):
    its size the largest that stays linear at weights 1 with the output held to that
    share of the limit (:func:`hexagcs.tune.linear_step.linear_step_deg_s`), flown as the
    verification's prediction flies it (:func:`hexagcs.tune.steps.predicted_step`: the
    controller's own output and integrator limits). Where even the smallest is not
    linear (an integral term at its limit for much of the step, or the derivative's kick
    beyond the output), the weights are chosen on that step as it flies, limits and all:
    the step the weights were chosen on is the one predicted for the verification.

    The step is linear in each weight: y(w) = y₁ − Σ (1 − wᵢ)(y₁ − yᵢ₀), with y₁ the step at
    all weights 1 and yᵢ₀ the one with weight i at 0, so len(names) + 1 flights give every
    weight on :data:`WEIGHT_GRID`; the choice is flown to confirm it (the output and
    integrator limits are not linear).
    """
    from hexagcs.tune.linear_step import linear_step_deg_s

    model = loop_model(ctl.autopilot)
    names = tuple(target.names)
    ones = {n: 1.0 for n in names}
    duration = step_horizon(design)
    amplitude, step_deg_s, linear = None, None, None
    tries = CONFIRM_TRIES
    if target.output_share is not None:
        t_lin, y_lin = _fly(plant, model.weighted(ctl, ones), loop, duration)
        rise_lin = _metrics(t_lin, y_lin)[1]
        if math.isfinite(rise_lin) and rise_lin > 0.0:
            duration = min(duration, CHOICE_RISES * rise_lin)
        share = float(target.output_share)
        step_deg_s, linear = linear_step_deg_s(
            plant, model.weighted(ctl, ones), duration, share, loop.sim_rate_hz
        )
        amplitude = math.radians(step_deg_s)
        tries = CONFIRM_TRIES if linear else CONFIRM_TRIES_LIMITED

    def fly(weights: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        # with the controller's own limits, as the verification's prediction flies it
        return _fly(plant, model.weighted(ctl, weights), loop, duration, amplitude)

    t, y1 = fly(ones)
    os1, rise1 = _metrics(t, y1)
    base = dict(
        unweighted_overshoot_pct=os1,
        unweighted_rise_s=rise1,
        target_pct=target.overshoot_pct,
        step_deg_s=step_deg_s,
        linear=linear,
    )
    if os1 <= target.overshoot_pct or not np.all(np.isfinite(y1)):
        why = (
            f"weights kept at 1: the step overshoots {os1:.1f} % ≤ {target.overshoot_pct:g} % without them"
            if np.all(np.isfinite(y1))
            else "weights kept at 1: the step diverges"
        )
        return WeightChoice(ones, os1, rise1, why=why + _step_words(step_deg_s, linear), **base)
    parts = []
    for n in names:
        _, y0 = fly({**ones, n: 0.0})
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
    flown = []
    for _, _, w in ok[:tries]:
        tried += 1
        weights = dict(zip(names, map(float, w), strict=True))
        tt, y = fly(weights)
        os, rise = _metrics(tt, y)
        if math.isfinite(rise) and rise <= RISE_MAX_RATIO * rise1 * (1 + RISE_TIE):
            flown.append((os, rise, w))
        else:
            continue  # as flown the step creeps (a limit held it): not a choice
        if os <= target.overshoot_pct + CONFIRM_SLACK_PCT:
            text = ", ".join(f"{n} {v:g}" for n, v in weights.items())
            why = (
                f"{text}: the step overshoots {os:.1f} % (≤ {target.overshoot_pct:g} %) instead of "
                f"{os1:.1f} % at weights 1, the fastest rise of the weights that keep it "
                f"({rise * 1000:.0f} ms against {rise1 * 1000:.0f} ms); the poles, margins and "
                "disturbance rejection are the design's"
            )
            why += _step_words(step_deg_s, linear)
            return WeightChoice(weights, os, rise, why=why, tried=tried, **base)
    if not scored:
        why = "weights kept at 1: no weighted step rises" + _step_words(step_deg_s, linear)
        return WeightChoice(ones, os1, rise1, why=why, reached=False, **base)
    os_min, _, w = min(scored, key=lambda s: (s[0], s[1]))
    weights = dict(zip(names, map(float, w), strict=True))
    tt, y = fly(weights)
    os, rise = _metrics(tt, y)
    tried += 1
    if flown and not (math.isfinite(rise) and rise <= RISE_MAX_RATIO * rise1 * (1 + RISE_TIE)):
        # the least overshoot of the ranking creeps as flown: the least of those flown
        os, rise, w = min(flown, key=lambda s: (s[0], s[1]))
        weights = dict(zip(names, map(float, w), strict=True))
    elif not (math.isfinite(rise) and rise <= RISE_MAX_RATIO * rise1 * (1 + RISE_TIE)):
        why = (
            f"weights kept at 1: every weighted step flown rises over {RISE_MAX_RATIO:g}x "
            "slower than the unweighted one" + _step_words(step_deg_s, linear)
        )
        return WeightChoice(ones, os1, rise1, why=why, reached=False, tried=tried, **base)
    text = ", ".join(f"{n} {v:g}" for n, v in weights.items())
    why = (
        f"{text}: no weights keep {target.overshoot_pct:g} % with a rise at most "
        f"{RISE_MAX_RATIO:g}x the unweighted one; these overshoot least within it ({os:.1f} % "
        f"against {os1:.1f} % at weights 1, rise {rise * 1000:.0f} ms against {rise1 * 1000:.0f})"
    )
    why += _step_words(step_deg_s, linear)
    return WeightChoice(weights, os, rise, why=why, reached=False, tried=tried, **base)


def _step_words(step_deg_s: float | None, linear: bool | None) -> str:
    """What the choice's step was, for its ``why``."""
    if step_deg_s is None:
        return ""
    if linear:
        return f"; on the {step_deg_s:g}°/s step the verification flies, linear there"
    return (
        f"; on the {step_deg_s:g}°/s step the verification flies, flown with the output "
        "and integrator limits: no step of the verification's sizes stays linear"
    )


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
    red = (tu.reduction or {}).get("plant")
    if red and not choice.unweighted_overshoot_pct <= wild_pct():
        # The identified model's step is wild where the design left its slow poles out:
        # the verification's step is then predicted on the reduction designed on
        # (hexagcs.tune.steps.predicted_step), and the weights are chosen there.
        on_red = choose_weights(tu.design, tu.controller, as_continuous(red), loop, target)
        if on_red.unweighted_overshoot_pct <= wild_pct():
            choice = on_red
            choice.why += "; chosen on the reduction designed on, where the step is predicted"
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


def wild_pct() -> float:
    """The overshoot (%) beyond which a model's step is wild: the most a design may promise
    (:data:`hexagcs.tune.pipeline.DESIGNED_OS_MAX`), as :func:`hexagcs.tune.steps.wild_on_model`."""
    from hexagcs.tune.pipeline import DESIGNED_OS_MAX

    return DESIGNED_OS_MAX


def setpoint_target(profile: Any) -> SetpointTarget | None:
    """The profile's set-point weights and their overshoot target, None where it has none."""
    names: Sequence[str] = getattr(profile, "setpoint_weights", ())
    if not names:
        return None
    share = getattr(profile, "verify_output_share", None)
    return SetpointTarget(
        tuple(names),
        float(profile.setpoint_overshoot_pct),
        None if share is None else float(share),
    )


def weights_line(setpoint: Mapping[str, Any]) -> str:
    """One line for the report: the weights chosen and why."""
    return f"set-point weights: {setpoint.get('why', '')}"
