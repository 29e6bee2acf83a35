"""What the joint design says: each filter parameter that changes with its reason, and one
report line per filter and axis. Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from hexagcs.filters import analysis
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.joint.screening import NOISE_SLACK, PM_BUDGET_DEG
from hexagcs.filters.spectra import AXES


def axis_code(axis: str) -> str:
    """The axis's code in the autopilots' parameter names (``RLL``, ``PIT``, ``YAW``)."""
    from hexagcs.autopilots.base import AXIS_CODES

    return AXIS_CODES[axis]


def axis_of_param(name: str) -> str:
    """The axis a per-axis filter parameter is of (empty where it names none)."""
    return next((a for a in AXES if f"_{axis_code(a)}_" in name), "")


def filter_changes(params: Mapping[str, float], new: Mapping[str, float], fset: FilterSet,
                   per_axis: Mapping[str, Any], why: str, f_ref: float) -> list[dict[str, Any]]:  # fmt: skip
    """Each filter parameter that changes, with its reason."""
    out = []
    for name, value in new.items():
        old = params.get(name)
        if old is not None and math.isclose(float(old), float(value), rel_tol=1e-6, abs_tol=1e-6):
            continue
        role = fset.model.param_role(name)
        if role == "notch":
            reason = ("the harmonic notch on the motor harmonics: every chosen harmonic "
                      f"{analysis.HARMONIC_TARGET_DB:g} dB down at every throttle flown (or the "
                      f"deepest), least lag at {f_ref:.1f} Hz")  # fmt: skip
        elif role == "gyro":
            reason = f"gyro low-pass: {why}"
        elif role == "dterm":
            pick = per_axis.get(axis_of_param(name), {}).get("pick", {})
            reason = (f"D-term low-pass: within {NOISE_SLACK:g}x of the quietest D term and "
                      f"{PM_BUDGET_DEG:g}° of phase margin, the one losing least "
                      f"({pick.get('pm_loss_deg', math.nan):.1f}° before the gains were designed "
                      "again)")  # fmt: skip
        elif role == "error":
            reason = "error filter: as the analysis keeps it"
        else:
            reason = "set with the filters"
        out.append({"name": name, "old": old, "new": float(value), "reason": reason})
    return out


def _ordinal(kind: str) -> str:
    if kind.startswith("motor harmonic"):
        n = int(kind.split()[-1])
        return {1: "fundamental", 2: "2nd harmonic", 3: "3rd harmonic"}.get(n, f"{n}th harmonic")
    return kind


def report_lines(fset: FilterSet, rows: Sequence[dict], axes: Mapping[str, dict],
                 changes: Sequence[dict]) -> list[str]:  # fmt: skip
    """One line per filter and axis: what each filter does to the peaks, and the margin."""
    lines = []
    worst = {}
    for r in rows:
        if r["target_db"] is None:
            continue
        k = _ordinal(r["kind"])
        if k not in worst or r["attenuation_db"] < worst[k]["attenuation_db"]:
            worst[k] = r
    peaks = ", ".join(f"{k} {r['f_hz']:.0f} Hz −{r['attenuation_db']:.0f} dB"
                      for k, r in sorted(worst.items(), key=lambda kv: kv[1]["f_hz"]))  # fmt: skip
    notch = fset.notches[0] if fset.notches else None
    if notch is not None:
        lines.append(f"harmonic notch {notch.freq_hz:.1f} Hz, bandwidth {notch.bandwidth_hz:.1f} Hz, "
                     f"{notch.attenuation_db:g} dB, harmonics mask {notch.harmonics}"
                     + (f", reference throttle {notch.ref:.3f}" if notch.ref else ", fixed"))  # fmt: skip
    lines.append(
        f"gyro low-pass {fset.gyro_lpf_hz:g} Hz: {peaks or 'no peaks'} (worst over the throttle flown)"
    )
    for ax, a in axes.items():
        m = a["margins"]
        lag = a["filter_lag_deg"]
        cost = lag["feedback"] - lag["current_feedback"]
        d = a["dterm_lpf_hz"]
        dn = a["dterm_noise"]
        noise = ""
        if dn["chosen"] is not None:
            noise = f", D-term noise {dn['chosen']:.2g} predicted"
            was = [f"{dn[k]:.2g} {w}" for k, w in (("current_measured", "measured"),
                   ("current", "predicted")) if dn.get(k) is not None]  # fmt: skip
            if was:
                noise += f" (the current gains' {', '.join(was)} in the hover"
                noise += f": {dn['ratio']:.2f}x)" if dn.get("ratio") is not None else ")"
            noise += (
                "" if dn.get("traded") else f"; not traded: {dn['why']}" if dn.get("why") else ""
            )
        head = f"{ax}: " + (f"D-term low-pass {d:g} Hz, " if d is not None else "")
        lines.append(
            f"{head}phase margin {m['pm_deg']:.0f}° at {m['crossover_hz']:.1f} Hz "
            f"({-cost:+.0f}° from the filter change; the filters' lag there {lag['feedback']:.0f}° "
            f"on P and I, {lag['d']:.0f}° on D){noise}"
        )
    for c in changes:
        old = "unset" if c["old"] is None else f"{c['old']:g}"
        lines.append(f"{c['name']} {old} → {c['new']:g}: {c['reason']}")
    return lines
