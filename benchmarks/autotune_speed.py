"""Wall time of ``hexagcs autotune missions/thesis_sim.toml`` (the whole loop).

Prints one JSON object: wall_s (median of repeats), the phases of the last run, and per
axis what it designed and what the verification flight measured.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _axis_figures(a: dict) -> dict:
    """What the last run designed and flew on one axis (overshoots in %)."""
    designed, verified = a.get("designed") or {}, a.get("verified") or {}

    def r(x):
        return round(x, 1) if isinstance(x, (int, float)) else x

    return {
        "tuned": bool(a.get("params")),
        "designed_overshoot": r(designed.get("overshoot_pct")),
        "verified_overshoot": r(verified.get("overshoot_pct")),
        "doublet_design_fit": r(verified.get("doublet_design_fit_pct")),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "thesis_sim.toml"))
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    walls, phases = [], {}
    for _ in range(args.repeats):
        d = tempfile.mkdtemp(prefix="autotune-bench-")
        out = Path(d) / "a"
        t0 = time.perf_counter()
        cp = subprocess.run(
            [
                sys.executable,
                "-m",
                "hexagcs.cli",
                "autotune",
                args.mission,
                "--out",
                str(out),
                "--quiet",
            ],
            capture_output=True,
            text=True,
        )
        walls.append(time.perf_counter() - t0)
        if cp.returncode != 0:
            # the directory stays for a look at what went wrong
            print(json.dumps({"error": cp.stderr.strip()[-500:], "kept": str(out)}))
            sys.exit(1)
        summary = json.loads((out / "autotune.json").read_text())
        phases = summary["timings"]
        axes = {ax: _axis_figures(a) for ax, a in summary["axes"].items()}
        shutil.rmtree(d)
    out = {
        "wall_s": round(statistics.median(walls), 2),
        "runs": [round(w, 2) for w in walls],
        "phases": phases,
        "axes": axes,
    }
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
