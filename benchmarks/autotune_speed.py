"""Wall time of ``hexagcs autotune missions/thesis_sim.toml`` (the whole loop).

Prints one JSON object: wall_s (median of repeats), the phases of the last run, and per
axis what it designed and what the verification flight measured. A run that fails prints
why instead (``error``: exit code or signal, the command's last lines, the campaign's
status and reason, the load average before and after) and exits 1.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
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


def _tail(text: str, lines: int = 12) -> list[str]:
    return [x for x in text.strip().splitlines() if x.strip()][-lines:]


def _failure(cp: subprocess.CompletedProcess, out: Path, wall_s: float, load0: tuple) -> dict:
    """Why a run failed, as far as its exit, its output and its directory tell.

    The exit code (a signal's name when it was killed; codes in docs/groundstation.md
    "Exit codes"), the last lines it wrote, the campaign's status and reason from its
    manifest, and the machine's load average before and after: a loaded machine is the
    usual suspect, and the figures say whether it was one.
    """
    code = cp.returncode
    why: dict = {"exit_code": code, "wall_s": round(wall_s, 2), "kept": str(out)}
    if code < 0:
        why["killed_by"] = signal.Signals(-code).name
    why["stderr"] = _tail(cp.stderr)
    if not why["stderr"]:
        why["stdout"] = _tail(cp.stdout)
    manifest = out / "campaign" / "manifest.json"
    try:
        m = json.loads(manifest.read_text())
        why["campaign"] = {"status": m.get("status"), "reason": m.get("reason")}
    except (OSError, ValueError) as exc:
        why["campaign"] = f"no manifest to read ({exc.__class__.__name__})"
    if not (out / "autotune.json").exists():
        why["autotune_json"] = "not written"
    why["load_before"] = [round(x, 2) for x in load0]
    why["load_after"] = [round(x, 2) for x in os.getloadavg()]
    return why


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
        load0 = os.getloadavg()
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
        try:
            summary = (
                json.loads((out / "autotune.json").read_text()) if cp.returncode == 0 else None
            )
        except (OSError, ValueError):
            summary = None
        if summary is None:
            # the directory stays for a look at what went wrong
            error = _failure(cp, out, walls[-1], load0)
            print(json.dumps({"error": error, "runs": [round(w, 2) for w in walls]}, indent=2))
            print(f"autotune_speed: run {len(walls)} failed (exit {cp.returncode}); "
                  f"see 'error' above and {out}", file=sys.stderr)  # fmt: skip
            sys.exit(1)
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
