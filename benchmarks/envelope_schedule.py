"""The flown rate-loop crossover across the envelope on hexa-sitl, without and with the
onboard gain schedule that ``hexagcs envelope`` fits.

1. ``missions/envelope_sim.toml`` is flown on a local hexa-sitl (one flight, four
   operating points: hover at 25/50/75 % throttle by the payload on a full battery, and
   the 50 % payload on an empty one) and ``hexagcs envelope`` fits the schedule
   (``ATC_GS_*``) from the roll and pitch plants identified at each point.
2. At each of five points (throttle 25, 50 and 75 % at 12.6 V, and the 50 % payload at
   12.6 V and 10.5 V, 3.5 V a cell) the vehicle's own flight software is flown headless
   with a roll chirp added at the controller output (0.5–8 Hz), schedule off, then on with
   the fitted parameters. The loop's crossover is measured from the flight, not from a
   model: with d the excitation and u_c the controller's part of the output, the loop is
   L = −S(d, u_c)/S(d, u_c + d) (cross spectra), and the crossover is where |L| falls to 1.

The JSON ends with ``goals``: the crossover's spread over the points with the schedule
within ±10 %, with its figure, limit and whether it is met (the spread without it beside).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hexagcs.campaigns.mission import load_mission  # noqa: E402
from hexagcs.campaigns.runner import Options, run_campaign  # noqa: E402
from hexagcs.ident.envelope import BAND_HZ, loop_crossover  # noqa: E402
from hexagcs.ident.envelope_cli import build  # noqa: E402
from hexagcs.tune.thrust_curve import spread_pct  # noqa: E402
from sitl.headless import Scenario, run_scenario  # noqa: E402

POINTS = {
    "thr25": {"SIM_MASS": 1.33},
    "thr50": {"SIM_MASS": 2.02},
    "thr75": {"SIM_MASS": 2.40},
    "full": {"SIM_MASS": 2.02, "SIM_BATT_V": 12.6},
    "empty": {"SIM_MASS": 2.02, "SIM_BATT_V": 10.5},
}
GOAL_SPREAD_PCT = 10.0
ROLL_OUTPUT = 10  # SID_AXIS: roll, at the controller output
CHIRP = (0.5, 8.0, 40.0, 8.0)  # f0, f1 (Hz), length (s), amplitude (%)


def chirp(t: np.ndarray) -> np.ndarray:
    f0, f1, dur, amp = CHIRP
    k = np.log(f1 / f0) / dur
    x = amp * np.sin(2 * np.pi * f0 * (np.exp(k * t) - 1.0) / k)
    return np.where((t >= 0) & (t < dur), x, 0.0)


def flown_crossover(params: dict, seed: int) -> dict:
    """Fly the chirp headless; the crossover (Hz) and phase margin (deg) measured."""
    lead = 2.0

    def excitation(tt: np.ndarray):
        return chirp(tt - lead), np.full(tt.size, ROLL_OUTPUT)

    res = run_scenario(Scenario(duration=lead + CHIRP[2] + 0.5, start_altitude=5.0,
                                excitation=excitation, params=params, seed=seed, poshold=1.0))  # fmt: skip
    on = (res.t >= lead) & (res.t < lead + CHIRP[2])
    fc, pm = loop_crossover(res["excitation"][on], res["up"][on], res.control_hz, CHIRP[:2])
    if fc is None:
        return {"crossover_hz": None}
    return {"crossover_hz": round(fc, 3), "phase_margin_deg": round(pm, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="envelope-schedule-") as tmp:
        out = Path(tmp) / "c"
        res = asyncio.run(run_campaign(load_mission(ROOT / "missions" / "envelope_sim.toml"),
                                       out, Options(speedup=20)))  # fmt: skip
        doc = build(str(out), ("roll", "pitch"), BAND_HZ, None)
    schedule = doc["advice"]["params"]
    rows: dict[str, dict] = {}
    for name, p in POINTS.items():
        rows[name] = {
            "params": p,
            "without": flown_crossover(dict(p), args.seed),
            "with": flown_crossover({**p, **schedule}, args.seed),
        }

    def spread(key: str, names) -> float | None:
        fc = [rows[n][key]["crossover_hz"] for n in names]
        return None if None in fc else round(spread_pct(fc), 2)

    thr, bat = ("thr25", "thr50", "thr75"), ("full", "empty")
    figures = {
        "throttle_25_75_without_pct": spread("without", thr),
        "throttle_25_75_with_pct": spread("with", thr),
        "battery_full_empty_without_pct": spread("without", bat),
        "battery_full_empty_with_pct": spread("with", bat),
        "all_points_without_pct": spread("without", POINTS),
        "all_points_with_pct": spread("with", POINTS),
    }
    goals = []
    for key in ("throttle_25_75_with_pct", "battery_full_empty_with_pct", "all_points_with_pct"):
        fig = figures[key]
        goals.append({"goal": f"crossover_spread_{key.removesuffix('_with_pct')}",
                      "figure": fig, "limit": GOAL_SPREAD_PCT,
                      "without_schedule": figures[key.replace("_with_", "_without_")],
                      "met": fig is not None and fig <= GOAL_SPREAD_PCT})  # fmt: skip
    result = {
        "campaign": {
            "status": res.status,
            "points": {
                n: {"throttle": p["throttle"], "battery_v": p["battery_v"]}
                for n, p in doc["points"].items()
            },
            "changes": doc["changes"],
        },  # fmt: skip
        "schedule": schedule,
        "schedule_fit": doc["advice"].get("fit"),
        "points": rows,
        "spread": figures,
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "goals": goals,
    }
    print(json.dumps(result) if args.json else json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
