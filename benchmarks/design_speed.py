"""Wall time of the grid design of one axis (``tune_axis``), against its reference path.

Each plant is tuned as autotune tunes it (the fastest pole pair on the grid that keeps the
margins and the step), first with the readings autotune uses, then in the same process
with the readable references the tests hold them to: the margins by python-control's
``stability_margins`` on an FRD (:func:`hexagcs.tune.margins.margins_from_response_reference`)
and the −mα rule's root locus one KP at a time (:func:`hexagcs.tune.dominant_poles._rule_slack`).
Both paths must choose the same pole pair and gains; the ratio of their medians is the
figure (the machine's load cancels out of it). A first untimed run per plant loads the
imports and the compiled kernels' caches.

``--json`` prints ``{"plants": {name: {"fast_s", "reference_s", "ratio", "same_design"}},
"fast_s", "reference_s", "ratio", "goals"}``: medians over ``--repeat`` runs, the totals
summed over the plants.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hexagcs.tune import dominant_poles, margins  # noqa: E402
from hexagcs.tune.checks import OnboardLoop  # noqa: E402
from hexagcs.tune.gains import DEFAULT_TF, default_gain  # noqa: E402
from hexagcs.tune.pipeline import tune_axis  # noqa: E402
from hexagcs.tune.plant import Plant  # noqa: E402

AC_LOOP = OnboardLoop(rate_hz=400.0, out_max=1.0, step=np.radians(20.0))
AC_SETTINGS = {"fltd_hz": 20.0, "fltt_hz": 20.0, "flte_hz": 0.0}
HEXA_LOOP = OnboardLoop(imax=default_gain("roll", "IMAX"), tf=DEFAULT_TF)

#: name: (plant, loop, autopilot, settings)
PLANTS = {
    "arducopter_roll_8ms": (
        Plant([46822.0], [1.0, 132.1, 269.2], 0.008),
        AC_LOOP,
        "arducopter",
        AC_SETTINGS,
    ),
    "arducopter_roll_2ms": (
        Plant([46822.0], [1.0, 132.1, 269.2], 0.002),
        AC_LOOP,
        "arducopter",
        AC_SETTINGS,
    ),
    "thesis_roll_5.5": (
        Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024), 0.0),
        HEXA_LOOP,
        None,
        None,
    ),
}
#: The grid design of one axis should take no more than this (s), so that autotune's
#: design stage stays a small part of its flight.
AXIS_DESIGN_MAX_S = 2.0


def _scalar_rule_slacks(plant, lam, kps, bound, p0, p1):
    return np.array([dominant_poles._rule_slack(plant, lam, float(k), bound, p0, p1) for k in kps])


@contextlib.contextmanager
def reference_path():
    """The margins and the root locus read by their reference versions."""
    saved = margins.margins_from_response, dominant_poles._rule_slacks
    margins.margins_from_response = margins.margins_from_response_reference
    dominant_poles._rule_slacks = _scalar_rule_slacks
    try:
        yield
    finally:
        margins.margins_from_response, dominant_poles._rule_slacks = saved


def timed(name: str) -> tuple[float, tuple]:
    plant, loop, autopilot, settings = PLANTS[name]
    t0 = time.perf_counter()
    tu = tune_axis("roll", plant, loop, autopilot=autopilot, settings=settings)
    return time.perf_counter() - t0, (tu.lam, round(tu.kp, 9), round(tu.ki, 9), round(tu.kd, 9))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the JSON object only")
    ap.add_argument("--repeat", type=int, default=3, help="runs per plant and path")
    args = ap.parse_args()
    out: dict = {"plants": {}, "load": list(os.getloadavg())}
    for name in PLANTS:  # imports and the compiled kernels' caches load once, untimed
        timed(name)
    for name in PLANTS:
        fast, ref, designs = [], [], set()
        for _ in range(args.repeat):
            s, d = timed(name)
            fast.append(s)
            designs.add(d)
            with reference_path():
                s, d = timed(name)
            ref.append(s)
            designs.add(d)
        f, r = statistics.median(fast), statistics.median(ref)
        out["plants"][name] = {
            "fast_s": f,
            "reference_s": r,
            "ratio": r / f,
            "same_design": len(designs) == 1,
        }
    out["fast_s"] = sum(p["fast_s"] for p in out["plants"].values())
    out["reference_s"] = sum(p["reference_s"] for p in out["plants"].values())
    out["ratio"] = out["reference_s"] / out["fast_s"]
    out["load"] += list(os.getloadavg())
    worst = max(p["fast_s"] for p in out["plants"].values())
    out["goals"] = {
        "axis_design_s": {
            "figure": worst,
            "limit": AXIS_DESIGN_MAX_S,
            "met": worst <= AXIS_DESIGN_MAX_S,
        },
        "same_design": {
            "figure": all(p["same_design"] for p in out["plants"].values()),
            "limit": True,
            "met": all(p["same_design"] for p in out["plants"].values()),
        },
    }
    text = json.dumps(out, indent=None if args.json else 2)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
