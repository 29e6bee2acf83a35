"""Wall time of a whole campaign against a local SITL at the fastest reliable speedup.

Prints one JSON object: wall_s (median), sim_s (flight time, arm to disarm), the status,
the runs, and the phases' shares. Default mission: missions/thesis_sim.toml (three 300 s
chirps and three doublets, about 16 minutes of flight), onboard path, speedup max.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import tempfile
import time
from pathlib import Path

from hexagcs.campaigns.mission import load_mission
from hexagcs.campaigns.runner import Options, run_campaign

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "thesis_sim.toml"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speedup", default="max")
    args = ap.parse_args()
    mission = load_mission(args.mission)
    speed = args.speedup if args.speedup == "max" else float(args.speedup)
    runs = []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = asyncio.run(run_campaign(mission, Path(d) / "c", Options(speedup=speed)))
            wall = time.perf_counter() - t0
            runs.append(
                {
                    "wall_s": round(wall, 2),
                    "sim_s": res.sim_s,
                    "status": res.status,
                    "manifest_wall_s": res.wall_s,
                    "run": i,
                }
            )
    out = {
        "mission": mission.name,
        "speedup": args.speedup,
        "wall_s": statistics.median(r["wall_s"] for r in runs),
        "sim_s": statistics.median(r["sim_s"] for r in runs),
        "realtime_factor": round(statistics.median(r["sim_s"] / r["wall_s"] for r in runs), 1),
        "status": [r["status"] for r in runs],
        "runs": runs,
    }
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
