"""What is designed against what flies: ``hexagcs autotune`` on hexa-sitl and ArduCopter.

For ``missions/linear_sim.toml`` and ``missions/thesis_sim.toml`` on hexa-sitl (one run per
campaign seed, ``--seeds``, default 1-5) and ``missions/arducopter_hexa.toml`` on
ArduCopter's SITL (``--arducopter-runs``, default 3; skipped without the binary in
``HEXAGCS_ARDUCOPTER``), per axis: the model identified and the model designed on,
designed and verified overshoot (%) and rise (s), and on hexa-sitl the design model's
largest error against the simulator's truth over 0.3-4 Hz. "Designed" is what the flight is
judged against (``judged_against``): the step autotune predicted for the verification (the
gains' discrete controller against the identified model, driven as the verification
drives the rate loop, measured as the flight is); the design's own step Gc(s) is
``design_step_*``.

Goals: |verified − designed overshoot| ≤ 5 points and the verified rise within 15 % of the
designed one on every axis and run; on hexa-sitl the design model within 1 dB / 5° of the
truth on linear_sim and 2 dB / 10° on thesis_sim. The JSON ends with ``goals``: for each
goal its figure (the worst over the runs), its limit and whether it is met.

``--only hexa-sitl|arducopter`` runs one part, ``--missions`` some of hexa-sitl's campaigns,
and ``--keep DIR`` keeps every run's autotune directory there. The machine's load slows the runs but does
not change the figures of hexa-sitl (lockstep simulation); ArduCopter's SITL runs at
lockstep ``--speedup`` too.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from hexagcs.campaigns.mission import load_mission  # noqa: E402
from hexagcs.errors import HexaError  # noqa: E402
from hexagcs.tune.advice import OVERSHOOT_GAP_PTS, RISE_SHARE  # noqa: E402
from hexagcs.tune.autotune import autotune  # noqa: E402

TRUTH_LIMITS = {"linear_sim": (1.0, 5.0), "thesis_sim": (2.0, 10.0)}
SPEEDUP = 10  # ArduCopter's SITL: the lockstep speedup its log keeps every record at


def _r(x, p=4):
    return round(float(x), p) if isinstance(x, int | float) else None


def axis_row(a: dict, ident: dict) -> dict:
    """One axis of one run: models, designed and verified step, truth error."""
    dv = a.get("design_vs_flight") or {}
    d, v = dv.get("designed") or {}, dv.get("verified") or {}
    truth = ident.get("design_truth") or {}
    return {
        "tuned": bool(a.get("params")),
        "identified_model": a.get("model"),
        "design_model": a.get("design_model"),
        "judged_against": dv.get("judged_against"),
        "design_step_overshoot_pct": _r((dv.get("design_step") or {}).get("overshoot_pct"), 2),
        "design_step_rise_s": _r((dv.get("design_step") or {}).get("rise_s")),
        "designed_overshoot_pct": _r(d.get("overshoot_pct"), 2),
        "verified_overshoot_pct": _r(v.get("overshoot_pct"), 2),
        "overshoot_gap_pts": _r(dv.get("overshoot_gap_pts"), 2),
        "designed_rise_s": _r(d.get("rise_s")),
        "verified_rise_s": _r(v.get("rise_s")),
        "rise_ratio": _r(dv.get("rise_ratio"), 3),
        "truth_mag_err_db": _r(truth.get("max_mag_err_db"), 2),
        "truth_phase_err_deg": _r(truth.get("max_phase_err_deg"), 1),
        "verdict": dv.get("verdict"),
    }


def run_once(mission, out: Path, address: str | None) -> dict:
    """One autotune; a run that fails (a campaign aborted under load) is kept with why."""
    t0 = time.monotonic()
    try:
        summary = asyncio.run(autotune(mission, out, address=address))
    except HexaError as exc:
        return {"wall_s": _r(time.monotonic() - t0, 1), "error": str(exc), "axes": {}}
    return {
        "wall_s": _r(time.monotonic() - t0, 1),
        "axes": {
            ax: axis_row(a, summary.get("ident", {}).get(ax, {}))
            for ax, a in summary["axes"].items()
        },
    }


def hexa_sitl_runs(work: Path, seeds: list[int], missions: list[str] | None = None) -> dict:
    out: dict[str, list] = {}
    for name in missions or list(TRUTH_LIMITS):
        base = load_mission(ROOT / "missions" / f"{name}.toml")
        out[name] = []
        for seed in seeds:
            mission = dataclasses.replace(base, seed=seed)
            res = run_once(mission, work / f"{name}-{seed}", None)
            out[name].append({"seed": seed, **res})
    return out


def arducopter_runs(work: Path, runs: int) -> list:
    from arducopter import ENV_VAR, ArduCopterSitl

    if not os.environ.get(ENV_VAR):
        return []
    mission = load_mission(ROOT / "missions" / "arducopter_hexa.toml")
    out = []
    for i in range(runs):
        with ArduCopterSitl(work / f"sitl-{i}", SPEEDUP) as sitl:
            out.append({"run": i + 1, **run_once(mission, work / f"arducopter-{i}", sitl.address)})
    return out


def _worst(rows, key, f=abs):
    vals = [f(r[key]) for r in rows if r.get(key) is not None]
    return max(vals) if vals else None


def goals(hexa: dict, ardu: list) -> dict:
    """Each goal with its figure (the worst over runs and axes), limit and whether met."""
    axes = [a for runs in hexa.values() for run in runs for a in run["axes"].values() if a["tuned"]]
    axes += [a for run in ardu for a in run["axes"].values() if a["tuned"]]
    gap = _worst(axes, "overshoot_gap_pts")
    rise = _worst(axes, "rise_ratio", lambda x: abs(x - 1.0))
    out = {
        "overshoot_gap_pts": {
            "figure": gap,
            "limit": OVERSHOOT_GAP_PTS,
            "met": gap is not None and gap <= OVERSHOOT_GAP_PTS,
        },
        "rise_share": {
            "figure": None if rise is None else round(rise, 3),
            "limit": RISE_SHARE,
            "met": rise is not None and rise <= RISE_SHARE,
        },
    }
    for name, (db, deg) in TRUTH_LIMITS.items():
        rows = [a for run in hexa.get(name, []) for a in run["axes"].values() if a["tuned"]]
        mag, ph = _worst(rows, "truth_mag_err_db"), _worst(rows, "truth_phase_err_deg")
        out[f"{name}_truth_db"] = {
            "figure": mag,
            "limit": db,
            "met": mag is not None and mag <= db,
        }
        out[f"{name}_truth_deg"] = {
            "figure": ph,
            "limit": deg,
            "met": ph is not None and ph <= deg,
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print the JSON object only")
    ap.add_argument("--seeds", default="1,2,3,4,5", help="hexa-sitl campaign seeds")
    ap.add_argument("--arducopter-runs", type=int, default=3)
    ap.add_argument("--only", choices=("hexa-sitl", "arducopter"))
    ap.add_argument(
        "--missions",
        default=",".join(TRUTH_LIMITS),
        help="hexa-sitl campaigns, of " + ", ".join(TRUTH_LIMITS),
    )
    ap.add_argument(
        "--keep",
        type=Path,
        help="keep each run's autotune directory (campaign, models, verification) under this",
    )
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    missions = [m.strip() for m in args.missions.split(",") if m.strip()]
    unknown = sorted(set(missions) - set(TRUTH_LIMITS))
    if unknown:
        ap.error(f"unknown mission {', '.join(unknown)}: one of {', '.join(TRUTH_LIMITS)}")
    with tempfile.TemporaryDirectory(prefix="design-vs-flight-") as d:
        work = args.keep or Path(d)
        work.mkdir(parents=True, exist_ok=True)
        hexa = hexa_sitl_runs(work, seeds, missions) if args.only != "arducopter" else {}
        ardu = arducopter_runs(work, args.arducopter_runs) if args.only != "hexa-sitl" else []
    res = {
        "load_avg_1min": _r(os.getloadavg()[0], 2),
        "hexa_sitl": hexa,
        "arducopter": ardu,
        "goals": goals(hexa, ardu),
    }
    print(json.dumps(res) if args.json else json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
