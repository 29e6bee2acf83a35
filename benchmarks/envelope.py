"""How far ``hexagcs autotune`` holds across vehicles: hexa-sitl under five conditions.

Each condition is a set of hexa-sitl's own ``SIM_*`` parameters put into the mission's
``[mission.params]`` (set before take-off, restored after), flown for each seed
(``--seeds``, the mission's and the vehicle's seed) with ``hexagcs autotune`` (robust gate
on, as a user runs it):

- ``calm``: the mission as it is;
- ``wind``: a 5 m/s wind (``SIM_WIND_SPD``) with 1 m/s of turbulence per axis
  (``SIM_WIND_TURB``, its default correlation time);
- ``mass``: the mass 30 % up (``SIM_MASS``), flown on a 4S pack at its nominal 3.7 V a
  cell (``SIM_BATT_V`` 14.8 V) as such a vehicle would be: on the 3S pack of the others it
  hovers at 99 % of its rotors' range (``sitl.model.plant.hover_trim``), where no attitude
  can be excited and hexagcs refuses it after the take-off; on 4S it hovers at 67 %;
- ``inertia_motor``: the moments of inertia ×4 (``SIM_IXX/IYY/IZZ``) and the motors' lag ×3
  (the motor and propeller inertia ``SIM_MOT_IP``, whose ratio to the motor constants is
  the motor's mechanical time constant of (3.33)), with the altitude hold slowed as such a
  vehicle's owner sets it for its motors (``PSC_POSZ_P`` 0.5, ``PSC_VELZ_I`` 0.2): with
  the defaults and the slow motors it limit-cycles (±0.7 m, the throttle end to end; with
  ``PSC_ACCZ_K`` halved ±0.9 m), and hexagcs refuses to excite a hover that is not steady;
- ``battery``: a battery near empty, 3.5 V a cell of the 3S pack (``SIM_BATT_V`` 10.5 V):
  it hovers at 88 % of its rotors' range. hexa-sitl has no battery failsafe, so nothing
  needs setting below the test voltage; what ended the first runs here was the vehicle
  sinking to the ground under the mission's full-size chirps and disarming there. hexagcs
  now scales every amplitude to the thrust left above the hover.

Per run: the campaign's hover throttle, the share of the mission's amplitudes flown and
its events (a manoeuvre the vehicle's guard stopped, flown again smaller). Per condition,
seed and axis: tuned or refused (and why), the disturbance's share of the identification
record (output variance in the band the excitation does not explain), the verified rate step's overshoot
and rise against the step predicted for it (the design as the verification flies it), the
angle step's overshoot, and the tracking RMS of the rate doublet (rate against its target).
The JSON ends with ``goals``: every condition tuned, verified rate overshoot ≤ 10 %, rise
within 20 % of the prediction, angle-step overshoot ≤ 5 %, each with its figure (the worst
over runs and axes), limit and whether it is met.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sitl.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent

#: hexa-sitl's defaults the conditions scale (sitl/model/airframe.py, thruster.py).
BASE = {"SIM_MASS": 2.1, "SIM_IXX": 0.04, "SIM_IYY": 0.04, "SIM_IZZ": 0.075, "SIM_MOT_IP": 4.3e-5}
CONDITIONS = {
    "calm": {},
    "wind": {"SIM_WIND_SPD": 5.0, "SIM_WIND_TURB": 1.0},
    "mass": {"SIM_MASS": 1.3 * BASE["SIM_MASS"], "SIM_BATT_V": 14.8},
    "inertia_motor": {
        **{k: 4.0 * BASE[k] for k in ("SIM_IXX", "SIM_IYY", "SIM_IZZ")},
        "SIM_MOT_IP": 3.0 * BASE["SIM_MOT_IP"],
        "PSC_POSZ_P": 0.5,
        "PSC_VELZ_I": 0.2,
    },
    "battery": {"SIM_BATT_V": 10.5},
}
GOALS = {
    "tunes_every_condition": 1.0,
    "verified_rate_overshoot_pct": 10.0,
    "rise_vs_design": 0.20,
    "angle_step_overshoot_pct": 5.0,
}


def mission_text(base: str, params: dict[str, float], seed: int) -> str:
    """``base`` (a mission file's text) with ``seed`` and ``params`` in [mission.params]."""
    text = re.sub(r"(?m)^seed\s*=.*$", f"seed = {seed}", base)
    lines = "".join(f"{k} = {v:.6g}\n" for k, v in params.items())
    if not lines:
        return text
    if "[mission.params]" in text:
        return text.replace("[mission.params]\n", "[mission.params]\n" + lines, 1)
    at = text.index("[[manoeuvre]]")
    return text[:at] + "[mission.params]\n" + lines + "\n" + text[at:]


def _num(x) -> float | None:
    return round(float(x), 4) if isinstance(x, (int, float)) and math.isfinite(x) else None


def _rms_dps(path: Path) -> float | None:
    """RMS of the rate against its target over a verification doublet (deg/s)."""
    if not path.exists():
        return None
    z = np.load(path)
    return _num(math.degrees(float(np.sqrt(np.mean((z["y"] - z["ref"]) ** 2)))))


def axis_row(summary: dict, ax: str, out: Path) -> dict:
    """One axis of one run: tuned or why not, the figures of the goals."""
    a = summary["axes"][ax]
    v, pred = a.get("verified") or {}, a.get("predicted") or a.get("designed") or {}
    row = {"tuned": bool(a.get("params"))}
    if not row["tuned"]:
        row["refused"] = a.get("error") or "; ".join(a.get("warnings", [])[:2]) or "no design"
        return row
    rise, rise_p = v.get("rise_s"), pred.get("rise_s")
    row.update(
        verified_overshoot_pct=_num(v.get("overshoot_pct")),
        predicted_overshoot_pct=_num(pred.get("overshoot_pct")),
        verified_rise_s=_num(rise),
        predicted_rise_s=_num(rise_p),
        rise_vs_design=_num(abs(rise / rise_p - 1.0)) if rise and rise_p else None,
        tracking_rms_dps=_rms_dps(out / "verify" / "datasets" / f"{ax}_doublet.npz"),
    )
    angle = (summary.get("angle") or {}).get(ax)
    if angle:
        av, ap = angle.get("verified") or {}, angle.get("predicted") or {}
        row.update(
            angle_p=angle.get("p"),
            angle_step_deg=angle.get("step_deg"),
            angle_overshoot_pct=_num(av.get("overshoot_pct")),
            angle_predicted_overshoot_pct=_num(ap.get("overshoot_pct")),
            angle_verdict=av.get("verdict") or angle.get("refused") or "not flown",
        )
    return row


def campaign_row(path: Path) -> dict:
    """What the campaign found about the vehicle: hover throttle, amplitudes, drift, events."""
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    f = (m.get("flights") or [{}])[-1]
    return {
        "hover_throttle_pct": f.get("hover_throttle_pct"),
        "amplitude_scale": f.get("amplitude_scale"),
        "drift_m": f.get("drift_m"),
        "events": m.get("events", []),
    }


def run_one(mission: str, params: dict, seed: int, keep: bool) -> dict:
    d = Path(tempfile.mkdtemp(prefix="envelope-"))
    src = d / "mission.toml"
    src.write_text(mission_text(Path(mission).read_text(), params, seed))
    out = d / "a"
    t0 = time.perf_counter()
    cp = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "autotune", str(src), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
    )
    res: dict = {"seed": seed, "wall_s": round(time.perf_counter() - t0, 1)}
    res["campaign"] = campaign_row(out / "campaign" / "manifest.json")
    try:
        summary = json.loads((out / "autotune.json").read_text()) if cp.returncode == 0 else None
    except (OSError, ValueError):
        summary = None
    if summary is None:
        lines = [x for x in cp.stderr.strip().splitlines() if x.strip()]
        res["error"] = {"exit_code": cp.returncode, "stderr": lines[-4:], "kept": str(d)}
        return res
    res["axes"] = {ax: axis_row(summary, ax, out) for ax in summary["axes"]}
    for ax, row in res["axes"].items():
        share = ((summary.get("ident") or {}).get(ax) or {}).get("disturbance") or {}
        row["disturbance_share"] = share.get("share")
    if keep:
        res["kept"] = str(d)
    else:
        shutil.rmtree(d)
    return res


def goals(results: dict) -> list[dict]:
    rows = [
        (cond, r, ax, row)
        for cond, runs in results.items()
        for r in runs
        for ax, row in (r.get("axes") or {}).items()
    ]
    expected = sum(len(runs) for runs in results.values())
    flown = sum(1 for runs in results.values() for r in runs if "axes" in r)
    tuned = [row["tuned"] for *_, row in rows]
    share = (sum(tuned) / len(tuned) if tuned else 0.0) * (flown / expected if expected else 0)

    def worst(key: str) -> float | None:
        vals = [row[key] for *_, row in rows if row.get(key) is not None]
        return max(vals) if vals else None

    figures = {
        "tunes_every_condition": round(share, 3),
        "verified_rate_overshoot_pct": worst("verified_overshoot_pct"),
        "rise_vs_design": worst("rise_vs_design"),
        "angle_step_overshoot_pct": worst("angle_overshoot_pct"),
    }
    out = []
    for name, limit in GOALS.items():
        fig = figures[name]
        met = fig is not None and (
            fig >= limit if name == "tunes_every_condition" else fig <= limit
        )
        out.append({"goal": name, "figure": fig, "limit": limit, "met": bool(met)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "thesis_sim.toml"))
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated (default 1,2,3)")
    ap.add_argument("--conditions", default=",".join(CONDITIONS), help="comma-separated subset")
    ap.add_argument("--keep", action="store_true", help="keep every run's directory")
    ap.add_argument("--progress", metavar="FILE", help="write the JSON so far after each run")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    chosen = [c for c in args.conditions.split(",") if c]
    unknown = [c for c in chosen if c not in CONDITIONS]
    if unknown:
        sys.exit(
            f"envelope: unknown condition {', '.join(unknown)} (known: {', '.join(CONDITIONS)})"
        )
    load0 = os.getloadavg()
    results: dict[str, list[dict]] = {c: [] for c in chosen}

    def document() -> dict:
        return {
            "mission": Path(args.mission).name,
            "seeds": seeds,
            "conditions": {c: CONDITIONS[c] for c in chosen},
            "load_before": [round(x, 2) for x in load0],
            "load_after": [round(x, 2) for x in os.getloadavg()],
            "results": results,
            "goals": goals(results),
        }

    for s in seeds:  # every condition once before the next seed: a cut-short run has all
        for c in chosen:
            results[c].append(run_one(args.mission, CONDITIONS[c], s, args.keep))
            if args.progress:
                atomic_write_text(Path(args.progress), json.dumps(document(), indent=1) + "\n")
    doc = document()
    print(json.dumps(doc) if args.json else json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
