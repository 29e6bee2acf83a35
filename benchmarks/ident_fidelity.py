"""Identification fidelity: how close the chosen models come to the simulator's truth.

Each mission is flown headless (``hexagcs.campaigns.headless``: its manoeuvres from
trimmed hover with its parameters and position hold, the onboard log cut into the same
datasets a campaign writes) once per seed, identified as ``hexagcs autotune`` identifies
it, and the chosen model of each axis scored against the exact hover dynamics over
0.3-4 Hz (``hexagcs.ident.fidelity``): per mission and axis the median and the worst of
the seeds' largest magnitude and phase errors and validation fits, the models chosen, and
whether the mission's goals hold on every seed (``hexagcs.ident.fidelity.MISSION_GOALS``:
the recommended mission roll and pitch 1 dB / 5 deg, yaw 2 dB / 10 deg, fits >= 90 %; the
thesis's 2 dB / 10 deg on every axis), and where hexa-sitl's excitation guard (SID_ANG_ERR)
would have stopped a manoeuvre (``events``: the headless run then flies it again stopped
there, so that its dataset holds what a flown campaign's would). Wall times are per seed
(flight, identification).

Run: ``python benchmarks/ident_fidelity.py [--json] [--seeds 1 2 3 4 5] [MISSION ...]``;
default missions: ``missions/linear_sim.toml`` (the one hexagcs recommends) and
``missions/thesis_sim.toml`` (Table 5.1).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MISSIONS = ("missions/linear_sim.toml", "missions/thesis_sim.toml")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("missions", nargs="*", default=list(DEFAULT_MISSIONS), metavar="MISSION")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from hexagcs.workers import single_threaded_blas

    single_threaded_blas()  # as the hexagcs command does
    import json

    import numpy as np

    from hexagcs.campaigns.headless import fly_headless
    from hexagcs.campaigns.mission import load_mission
    from hexagcs.ident.fidelity import SCORE_BAND_HZ, mission_goals, score_campaign

    out: dict = {"band_hz": list(SCORE_BAND_HZ), "seeds": args.seeds, "missions": {}}
    for path in args.missions:
        mission = load_mission(ROOT / path if not os.path.isabs(path) else path)
        goals, min_fit = mission_goals(mission.name)
        per_axis: dict[str, list] = {}
        fly_s, ident_s, events = [], [], []
        for seed in args.seeds:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                camp = fly_headless(mission, Path(tmp) / "c", seed=seed)
                # where the vehicle's guard would have cut a manoeuvre (its dataset ends there)
                doc = json.loads((camp / "manifest.json").read_text())
                events += [f"seed {seed}: {e}" for e in doc.get("events", [])]
                t1 = time.perf_counter()
                scores = score_campaign(camp)
                t2 = time.perf_counter()
            fly_s.append(t1 - t0)
            ident_s.append(t2 - t1)
            for axis, sc in scores.items():
                per_axis.setdefault(axis, []).append(sc)
            if not args.json:
                print(f"{mission.name} seed {seed}: " + "; ".join(
                    f"{a} {s.model} {s.mag_db:.2f} dB {s.phase_deg:.1f} deg fit {s.fit:.1f} %"
                    for a, s in scores.items()), file=sys.stderr)  # fmt: skip
        axes = {}
        for axis, scs in per_axis.items():
            mag = [s.mag_db for s in scs]
            ph = [s.phase_deg for s in scs]
            fit = [s.fit for s in scs]
            axes[axis] = {
                "mag_db_median": float(np.median(mag)), "mag_db_max": float(np.max(mag)),
                "phase_deg_median": float(np.median(ph)), "phase_deg_max": float(np.max(ph)),
                "fit_pct_median": float(np.median(fit)), "fit_pct_min": float(np.min(fit)),
                "models": [s.model for s in scs],
                "methods": sorted({s.method for s in scs}),
                "meets_goal_every_seed": all(s.meets(axis, goals, min_fit) for s in scs),
            }  # fmt: skip
        out["missions"][mission.name] = {
            "file": path, "axes": axes,
            "goals": {"max_error": {a: {"mag_db": g[0], "phase_deg": g[1]}
                                    for a, g in goals.items()}, "min_fit_pct": min_fit},
            "meets_goal": all(a["meets_goal_every_seed"] for a in axes.values()),
            "events": events,
            "fly_s_median": float(np.median(fly_s)), "ident_s_median": float(np.median(ident_s)),
        }  # fmt: skip
    out["loadavg"] = list(os.getloadavg())
    if args.json:
        print(json.dumps(out))
    else:
        for name, m in out["missions"].items():
            print(f"{name} ({m['file']}): goal {'met' if m['meets_goal'] else 'NOT met'}")
            for e in m["events"]:
                print(f"  event: {e}")
            for axis, a in m["axes"].items():
                print(f"  {axis:5s} max {a['mag_db_max']:.2f} dB {a['phase_deg_max']:.1f} deg "
                      f"(median {a['mag_db_median']:.2f} dB {a['phase_deg_median']:.1f} deg), "
                      f"fit min {a['fit_pct_min']:.1f} %; {', '.join(sorted(set(a['models'])))}")  # fmt: skip
        print(f"load average {out['loadavg']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
