"""The flight every drawn vehicle flies, and flying a chunk of draws.

The plan mirrors the verification flight of ``hexagcs autotune`` (a 20°/s rate step and a
±20°/s rate doublet per axis, the angle loop stepped aside for roll and pitch), then
hovers; the draw's wind and turbulence blow throughout, so the last part is a hover in
turbulence. It starts in trimmed hover at 10 m in ALT_HOLD with the position hold on.
Draws of one chunk fly in batches through the compiled kernel
(:func:`sitl.fast.batch.fly_cores`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hexagcs.robust.draws import draw
from hexagcs.robust.metrics import flight_metrics
from hexagcs.robust.spec import VaryItem

AXES = ("roll", "pitch", "yaw")
#: SID_AXIS codes of a rate input per axis (the vehicle's numbering, as ArduCopter's).
RATE_INPUT = {"roll": 7, "pitch": 8, "yaw": 9}
BATCH = 16  # vehicles per kernel call: enough to amortise the call, small in memory


@dataclass(frozen=True)
class Segment:
    """One manoeuvre of the plan: ``kind`` is "step", "doublet" or "hover"."""

    axis: str
    kind: str
    t0: float
    t1: float


@dataclass(frozen=True)
class FlightPlan:
    """Times (s) and amplitudes (°/s at this edge, rad/s inside) of the robust flight."""

    duration_s: float = 20.0
    altitude_m: float = 10.0
    settle_s: float = 1.0
    step_dps: float = 20.0
    step_s: float = 1.5
    pulse_s: float = 0.5
    gap_s: float = 1.0
    axes: tuple[str, ...] = AXES

    def segments(self) -> list[Segment]:
        out = []
        t = self.settle_s
        for ax in self.axes:
            out.append(Segment(ax, "step", t, t + self.step_s))
            t += self.step_s + self.gap_s
            out.append(Segment(ax, "doublet", t, t + 2 * self.pulse_s))
            t += 2 * self.pulse_s + self.gap_s
        if t >= self.duration_s:
            raise ValueError(f"the manoeuvres take {t:g} s, longer than the flight")
        out.append(Segment("all", "hover", t, self.duration_s))
        return out

    def excitation(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate reference (rad/s) and SID_AXIS code per control period."""
        values = np.zeros_like(t)
        axes = np.zeros_like(t)
        amp = math.radians(self.step_dps)
        for s in self.segments():
            if s.kind == "hover":
                continue
            on = (t >= s.t0) & (t < s.t1)
            if s.kind == "step":
                values[on] = amp
            else:
                mid = 0.5 * (s.t0 + s.t1)
                values[on] = np.where(t[on] < mid, amp, -amp)
            axes[on] = RATE_INPUT[s.axis]
        return values, axes


DEFAULT_PLAN = FlightPlan()


def plan_scenario(plan: FlightPlan, params=None, seed: int = 0, log_path=None):
    """The headless scenario of ``plan`` (ALT_HOLD, armed, position hold, in hover)."""
    from sitl.flight.modes import ALT_HOLD
    from sitl.headless import Scenario

    return Scenario(
        duration=plan.duration_s,
        params=dict(params or {}),
        seed=seed,
        mode=ALT_HOLD,
        poshold=1.0,
        rate_only=True,
        excitation=plan.excitation,
        start_altitude=plan.altitude_m,
        log_path=log_path,
    )


def plan_inputs(plan: FlightPlan, params: Mapping[str, float], control_hz: float) -> np.ndarray:
    """The kernel's per-period inputs for ``plan``."""
    from sitl.headless import build_inputs

    n = int(round(plan.duration_s * control_hz))
    return build_inputs(plan_scenario(plan), params, np.arange(n) / control_hz)


def vehicle_params(base: Mapping[str, float], values: Mapping[str, float]) -> dict[str, float]:
    """Checked parameters of one drawn vehicle: defaults, then ``base``, then the draw."""
    from sitl.headless import merged_params

    return merged_params({**base, **values})


def _with_draw(nominal: dict[str, float], values: Mapping[str, float]) -> dict[str, float]:
    """``nominal`` (already checked) with a draw's values, each checked on its own: the
    same result as :func:`vehicle_params`, without rebuilding the registry per draw."""
    from sitl.params import registry

    decl = _declarations(registry)
    out = dict(nominal)
    for name, value in values.items():
        why = decl[name].check(value)
        if why:
            raise ValueError(why)
        out[name] = float(value)
    return out


def _declarations(registry, _cache: dict = {}) -> dict:  # noqa: B006 - a module-lifetime cache
    if not _cache:
        _cache.update({p.name: p for p in registry()})
    return _cache


def fly_chunk(
    base: Mapping[str, float],
    items: Sequence[VaryItem],
    seed: int,
    indices: Sequence[int],
    plan: FlightPlan = DEFAULT_PLAN,
    batch: int = BATCH,
) -> list[dict[str, Any]]:
    """Draw and fly the vehicles ``indices`` of run ``seed``; one metrics row each.

    A drawn vehicle that cannot hover is not flown: its row says so (``feasible`` False)
    and carries the reason. Nor is one that hovers with less of its rotors' range left than
    a campaign excites with (:data:`hexagcs.campaigns.amplitude.HEADROOM_MIN`): at the top
    of their range no gains hold it, and a campaign refuses such a vehicle. Nor is one
    whose rotors at full throttle cannot hold its weight at the tilt a verification step
    may take (:data:`hexagcs.tune.steps.STEP_TILT_DEG`): it sinks through the steps
    whatever its gains (a heavy vehicle drawn 10 % heavier on weaker propellers, lifting
    1.05 times its weight, went unstable under every design the gate flew on it).
    """
    from hexagcs.campaigns.amplitude import HEADROOM_MIN
    from hexagcs.tune.steps import STEP_TILT_DEG
    from sitl.core import SimCore
    from sitl.fast.batch import fly_cores
    from sitl.headless import SimResult, start_in_hover
    from sitl.model.plant import full_thrust_ratio

    lift_min = 1.0 / math.cos(math.radians(STEP_TILT_DEG))

    nominal = vehicle_params(base, {})
    rows: dict[int, dict[str, Any]] = {}
    pending: list[tuple[int, Any, dict[str, float], SimCore]] = []
    for i in indices:
        d = draw(items, nominal, seed, i)
        head = {"index": d.index, "draw": d.label, "sim_seed": d.sim_seed, "values": d.values}
        try:
            p = _with_draw(nominal, d.values)
            core = SimCore(p, seed=d.sim_seed)
        except (ValueError, RuntimeError) as exc:
            rows[i] = {**head, "feasible": False, "reason": f"cannot fly: {exc}"}
            continue
        headroom = 1.0 - core.trim.throttle_pct / 100.0
        if headroom < HEADROOM_MIN:
            rows[i] = {
                **head,
                "feasible": False,
                "reason": f"cannot fly: it hovers at {core.trim.throttle_pct:.0f} % of its "
                "rotors' range, no thrust left to turn with",
            }
            continue
        lift = full_thrust_ratio(core.plant)
        if lift < lift_min:
            rows[i] = {
                **head,
                "feasible": False,
                "reason": f"cannot fly the steps: its rotors lift {lift:.3f} times its weight "
                f"at full throttle, {lift_min:.3f} hold it at {STEP_TILT_DEG:g}° of tilt",
            }
            continue
        start_in_hover(core, plan.altitude_m)
        pending.append((i, head, p, core))
    groups: dict[tuple[int, int], list] = {}
    for entry in pending:
        core = entry[3]
        groups.setdefault((core.n_rotors, core.nsub), []).append(entry)
    for group in groups.values():
        for a in range(0, len(group), batch):
            part = group[a : a + batch]
            hz = part[0][3].control_hz
            inputs = plan_inputs(plan, part[0][2], hz)
            recs = fly_cores([e[3] for e in part], inputs)
            t = np.arange(inputs.shape[0]) / hz
            for (i, head, p, core), rec in zip(part, recs, strict=True):
                res = SimResult(t, rec, inputs, core.n_rotors, hz, p)
                rows[i] = {**head, "feasible": True, **flight_metrics(res, plan)}
    return [rows[i] for i in indices]
