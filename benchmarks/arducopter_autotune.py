"""hexagcs's autotune against ArduPilot's own AutoTune on the ArduCopter SITL.

Two fresh SITL vehicles (``$HEXAGCS_ARDUCOPTER``, the hexarotor with ArduPilot's autotest
defaults, parameters wiped: the same starting gains), one after the other:

1. ``hexagcs autotune MISSION`` (default ``missions/arducopter_hexa.toml``): identification
   campaign through SYSTEMID, identification, tuning for AC_PID, upload, verification;
2. ArduCopter's AutoTune (mode 15, ``AUTOTUNE_AXES`` of the same axes, the vehicle's
   ``AUTOTUNE_AGGR`` unless ``--aggr``), landed and disarmed in AUTOTUNE so that it saves,
   then the same verification flight as hexagcs's (per axis its rate step, 20°/s or
   larger on a noisy axis, and a 20°/s doublet, in ACRO).
   When AutoTune gives up, it is flown again on a fresh vehicle (``failed_tries`` says why).

Prints one JSON object: per tuner ``flight_s`` (vehicle seconds armed to get the gains:
the campaign's flight, AutoTune's flight), ``wall_s``, ``verify_flight_s`` and per axis
P, I, D and what the verification measured (``overshoot_pct`` against the median of the
target the rate loop flew, ``overshoot_vs_stick_pct`` against the stick's 20°/s, ``rise_s``
10–90 % of the step, ``track_rms_dps``: RMS of the measured rate minus its target over the
step and the doublet); then the goals (hexagcs's flight at most a third of AutoTune's; on every axis
its rise within 1.2× of AutoTune's and its overshoot at most AutoTune's + 5 points), the
speedup and the load average. With ``--repeats N`` every figure is the median of N pairs
of runs (each run's figures under ``runs``), and the goals are judged on the medians.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from arducopter import ENV_VAR, ArduCopterSitl  # noqa: E402

from hexagcs.autopilots import ArduCopter  # noqa: E402
from hexagcs.campaigns.mission import load_mission  # noqa: E402
from hexagcs.errors import HexaError  # noqa: E402
from hexagcs.tune.ardupilot_autotune import run_ardupilot_autotune  # noqa: E402
from hexagcs.tune.autotune import STEP_DEG_S, autotune, verify  # noqa: E402

#: Lockstep speedup of the SITL. ArduCopter's loop, EKF and MAVLink stay reliable up to
#: 50× on two shared cores, but its log does not: at 15-50× it kept 37-87 % of the 400 Hz
#: RATE records of a verification flight, in holes of 15-50 ms that swallow a 20 ms rise
#: (and thin the campaign's data). At 10× it kept every record.
SPEEDUP = 10
#: ArduPilot's AutoTune now and then gives up on this SITL ("Rate D Gain Determination
#: Failed"); as a pilot would, it is flown again from the same starting parameters.
AUTOTUNE_TRIES = 3


def _r(x, p=4):
    return round(float(x), p) if isinstance(x, (int, float)) and math.isfinite(x) else None


def step_path(verify_dir: Path, verified: dict, axis: str) -> Path:
    """The step dataset the verification measured (a step flown again has its own)."""
    return verify_dir / verified.get("step_dataset", f"datasets/{axis}_step_up.npz")


def track_rms_dps(verify_dir: Path, verified: dict, axis: str) -> float | None:
    """RMS (deg/s) of measured rate − target over the axis's verification step and doublet."""
    errs = []
    for path in (
        step_path(verify_dir, verified, axis),
        verify_dir / "datasets" / f"{axis}_doublet.npz",
    ):
        if path.exists():
            z = np.load(path)
            errs.append(np.degrees(z["y"] - z["ref"]))
    if not errs:
        return None
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e**2)))


def stick_overshoot_pct(verify_dir: Path, verified: dict, axis: str) -> float | None:
    """Peak of the measured rate over the step the stick commanded (20°/s, or the larger
    step the verification flew), in %: the verification's overshoot is read against the
    median of the target the rate loop was given (RATE.RDes), which ACRO's attitude hold
    keeps above the stick's rate while a slow loop catches up."""
    path = step_path(verify_dir, verified, axis)
    if not path.exists():
        return None
    z = np.load(path)
    y, ref = z["y"], z["ref"]
    on = np.flatnonzero(np.abs(ref) > 0.5 * np.max(np.abs(ref)))
    if on.size < 5:
        return None
    sign = np.sign(np.median(ref[on]))
    peak = float(np.max(y[on[0] : on[-1] + 1] * sign))
    return max(0.0, peak / math.radians(verified.get("step_deg_s", STEP_DEG_S)) - 1.0) * 100.0


def axis_figures(gains: dict, verified: dict, verify_dir: Path, axis: str) -> dict:
    names = ArduCopter().rate_gain_names(axis)
    return {
        "P": _r(gains.get(names.p), 5),
        "I": _r(gains.get(names.i), 5),
        "D": _r(gains.get(names.d), 6),
        "overshoot_pct": _r(verified.get("overshoot_pct"), 2),
        "overshoot_vs_stick_pct": _r(stick_overshoot_pct(verify_dir, verified, axis), 2),
        "rise_s": _r(verified.get("rise_s"), 4),
        "track_rms_dps": _r(track_rms_dps(verify_dir, verified, axis), 3),
        # the longest hole of the log in the measured step's rise, and the step's flights
        "log_gap_s": _r(verified.get("log_gap_s"), 4),
        "step_flights": verified.get("step_flights"),
    }


def run_hexagcs(work: Path, mission: Path, speedup: float, axes: list[str]) -> dict:
    out = work / "hexagcs"
    with ArduCopterSitl(work / "sitl-hexagcs", speedup) as sitl:
        t0 = time.monotonic()
        summary = asyncio.run(
            autotune(load_mission(mission), out, address=sitl.address, robust_samples=0)
        )
        wall = time.monotonic() - t0
    t = summary["timings"]
    res = {
        "flight_s": _r(t.get("campaign_flight_s"), 2),
        "wall_s": _r(wall, 2),
        "verify_flight_s": _r(t.get("verify_flight_s"), 2),
        "phases_s": {k: v for k, v in t.items() if k.endswith("_s")},
        "axes": {},
    }
    for ax in axes:
        a = summary["axes"].get(ax, {})
        fig = axis_figures(a.get("params", {}), a.get("verified", {}), out / "verify", ax)
        fig["tuned"] = bool(a.get("params"))
        if not a.get("params"):
            fig["why"] = (a.get("warnings") or [a.get("error", "")])[-1]
        res["axes"][ax] = fig
    # the steps hexagcs flew (20°/s, larger on a noisy axis), for AutoTune's to fly the same
    res["steps"] = {
        ax: {k: a.get("verified", {}).get(k) for k in ("step_deg_s", "noise_cutoff_hz")}
        for ax, a in summary["axes"].items()
    }
    return res


def run_autotune(
    work: Path, speedup: float, axes: list[str], aggr: float | None, steps: dict | None = None
) -> dict:
    """ArduPilot's AutoTune and the verification of its gains; a try that AutoTune gives
    up on is flown again on a fresh vehicle, up to :data:`AUTOTUNE_TRIES`, and its reason
    kept under ``failed_tries`` (its flight is not counted in ``flight_s``)."""
    failed: list[str] = []
    for n in range(1, AUTOTUNE_TRIES + 1):
        where = work if n == 1 else work / f"autotune-try{n}"
        try:
            res = _autotune_once(where, speedup, axes, aggr, steps or {})
        except HexaError as exc:
            failed.append(str(exc))
            continue
        res["failed_tries"] = failed
        return res
    raise HexaError(f"AutoTune failed {AUTOTUNE_TRIES} times: {failed[-1]}")


def _autotune_once(
    work: Path, speedup: float, axes: list[str], aggr: float | None, steps: dict
) -> dict:
    rates = {ax: s["step_deg_s"] for ax, s in steps.items() if s.get("step_deg_s")}
    smooth = {ax: s["noise_cutoff_hz"] for ax, s in steps.items() if s.get("noise_cutoff_hz")}
    with ArduCopterSitl(work / "sitl-autotune", speedup) as sitl:
        t0 = time.monotonic()
        at = asyncio.run(
            run_ardupilot_autotune(sitl.address, work / "autotune", axes, aggressiveness=aggr)
        )
        wall = time.monotonic() - t0
        flight: dict[str, float] = {}
        verified = asyncio.run(
            verify(
                sitl.address, axes, work / "autotune-verify", flight=flight, rates=rates,
                smooth_hz=smooth,
            )
        )  # fmt: skip
    res = {
        "flight_s": _r(at["flight_s"], 2),
        "wall_s": _r(wall, 2),
        "verify_flight_s": _r(flight.get("flight_s"), 2),
        "tune_s": _r(at["tune_s"], 2),
        "saved": at["saved"],
        "axes": {
            ax: axis_figures(at["after"], verified.get(ax, {}), work / "autotune-verify", ax)
            for ax in axes
        },
        "angle_and_accel": {
            k: v for k, v in at["after"].items() if k.startswith(("ATC_ANG", "ATC_ACCEL"))
        },
    }
    return res


def goals(h: dict, a: dict) -> dict:
    out: dict = {}
    if h["flight_s"] and a["flight_s"]:
        ratio = h["flight_s"] / a["flight_s"]
        out["flight_ratio"] = _r(ratio, 3)
        out["flight_met"] = ratio <= 1.0 / 3.0
    for ax, ha in h["axes"].items():
        aa = a["axes"].get(ax, {})
        g: dict = {}
        if ha.get("rise_s") and aa.get("rise_s"):
            g["rise_ratio"] = _r(ha["rise_s"] / aa["rise_s"], 3)
            g["rise_met"] = ha["rise_s"] <= 1.2 * aa["rise_s"]
        if ha.get("overshoot_pct") is not None and aa.get("overshoot_pct") is not None:
            g["overshoot_pts_over"] = _r(ha["overshoot_pct"] - aa["overshoot_pct"], 2)
            g["overshoot_met"] = ha["overshoot_pct"] <= aa["overshoot_pct"] + 5.0
        out[ax] = g
    return out


def median_of(results: list[dict]) -> dict:
    """The median of each number over runs of the same shape (None where any run has none)."""
    first = results[0]
    out: dict = {}
    for k, v in first.items():
        vals = [r.get(k) for r in results]
        nums = [x for x in vals if isinstance(x, (int, float)) and not isinstance(x, bool)]
        if isinstance(v, dict):
            out[k] = median_of([x if isinstance(x, dict) else {} for x in vals])
        elif not nums or any(isinstance(x, bool) for x in vals):
            out[k] = v if all(x == v for x in vals) else vals
        else:  # a number in some run (None in a run that measured none, whichever it is)
            out[k] = _r(statistics.median(nums), 5) if len(nums) == len(vals) else None
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print the JSON object only")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "arducopter_hexa.toml"))
    ap.add_argument("--axes", default="roll,pitch,yaw")
    ap.add_argument("--speedup", type=float, default=SPEEDUP)
    ap.add_argument("--aggr", type=float, default=None, help="AUTOTUNE_AGGR for AutoTune")
    ap.add_argument("--repeats", type=int, default=1, help="pairs of runs (medians reported)")
    args = ap.parse_args()
    if not os.environ.get(ENV_VAR):
        print(f"error: {ENV_VAR} is not set (the path of an ArduCopter SITL binary)")
        return 2
    axes = [a.strip() for a in args.axes.split(",") if a.strip()]
    root = Path(tempfile.mkdtemp(prefix="arducopter-autotune-bench-"))
    hs, ats = [], []
    for i in range(max(args.repeats, 1)):
        work = root / f"run{i + 1}"
        hs.append(run_hexagcs(work, Path(args.mission), args.speedup, axes))
        ats.append(run_autotune(work, args.speedup, axes, args.aggr, hs[-1].get("steps")))
    h, a = (median_of(hs), median_of(ats)) if len(hs) > 1 else (hs[0], ats[0])
    result = {
        "hexagcs": h,
        "ardupilot_autotune": a,
        "goals": goals(h, a),
        "repeats": len(hs),
        "speedup": args.speedup,
        "mission": Path(args.mission).name,
        "load_avg": [round(x, 2) for x in os.getloadavg()],
        "work_dir": str(root),
    }
    if len(hs) > 1:
        result["runs"] = [
            {"hexagcs": x, "ardupilot_autotune": y, "goals": goals(x, y)}
            for x, y in zip(hs, ats, strict=True)
        ]
    print(json.dumps(result, indent=None if args.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
