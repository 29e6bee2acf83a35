"""hexagcs's autotune against PX4's own autotune on PX4's SITL (its SIH quad X).

Two fresh SITL vehicles (``$HEXAGCS_PX4``, booted with the campaign's logging profile and
PX4's defaults otherwise: the same starting gains), one after the other:

1. ``hexagcs autotune MISSION`` (default ``missions/px4_quadx_fast.toml``: the three rate
   chirps at once, then the three doublets at once): the campaign flown with
   MANUAL_CONTROL in ACRO, identification, design for PX4's RateControl, upload,
   verification;
2. PX4's autotune (MAV_CMD_DO_AUTOTUNE_ENABLE in POSCTL, the gains applied at the disarm,
   :mod:`hexagcs.autopilots.px4.autotune`), then the same verification flight as
   hexagcs's: per axis the rate step hexagcs flew (20°/s, larger on an axis whose rate is
   noisy: ``step_deg_s``) and a 20°/s doublet in ACRO, each step read through the same
   low-pass where its rate is noisy.

Prints one JSON object: per tuner ``flight_s`` (vehicle seconds armed to get the gains),
``wall_s``, ``verify_flight_s`` and per axis K, P, I, D and what the verification measured
(``overshoot_pct``, ``rise_s`` 10–90 %, ``track_rms_dps``: RMS of the measured rate minus
its target over the step and the doublet); then ``goals``: hexagcs's flight at most PX4
autotune's, and on every axis its tracking RMS at most 0.8 times, its rise within 1.1
times and its overshoot at most 5 points above PX4 autotune's; and ``grey_box_prediction``:
per axis and tuner the overshoot the verification measured beside the one PX4's grey-box
plant (:mod:`hexagcs.autopilots.px4.plant`, fitted to hexagcs's campaign) predicts for the
gains flown, with the gyro noise the step's record carries fed back and without.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from arducopter_autotune import _r, track_rms_dps  # noqa: E402
from px4 import CAMPAIGN_RC_PARAMS, ENV_VAR, Px4Sitl  # noqa: E402

from hexagcs.autopilots import PX4  # noqa: E402
from hexagcs.autopilots.px4.autotune import run_px4_autotune  # noqa: E402
from hexagcs.campaigns.mission import load_mission  # noqa: E402
from hexagcs.errors import HexaError  # noqa: E402
from hexagcs.tune.autotune import autotune, verify  # noqa: E402

#: PX4_SIM_SPEED_FACTOR, as the tests fly it. A loaded ground station's stick pauses cost
#: the ACRO excitation this many times their wall time in vehicle time (at a load average
#: of 15 on two cores pauses of 0.9 s wall held a stick for 4.5 s of flight and spoilt every
#: dataset); --speed 2 halves that, and takes longer.
SPEED = 5


def axis_figures(gains: dict, verified: dict, verify_dir: Path, axis: str) -> dict:
    prefix = PX4().rate_gain_names(axis).p[: -len("_P")]
    return {
        **{k: _r(gains.get(f"{prefix}_{k}"), 6) for k in ("K", "P", "I", "D")},
        "overshoot_pct": _r(verified.get("overshoot_pct"), 2),
        "rise_s": _r(verified.get("rise_s"), 4),
        "track_rms_dps": _r(track_rms_dps(verify_dir, verified, axis), 3),
        "step_flights": verified.get("step_flights"),
        "step_deg_s": verified.get("step_deg_s"),
        "noise_pct": _r(verified.get("noise_pct"), 2),
        "smoothed_hz": _r(verified.get("smoothed_hz"), 2),
        "step_dataset": verified.get("step_dataset"),
    }


def _vehicle(where: Path, speed: float) -> Px4Sitl:
    s = Px4Sitl(where, speed=speed, rc_params=CAMPAIGN_RC_PARAMS)
    s.wait_estimator()
    return s


def run_hexagcs(work: Path, mission: Path, speed: float) -> dict:
    out = work / "hexagcs"
    with _vehicle(work / "px4-hexagcs", speed) as sitl:
        t0 = time.monotonic()
        try:
            summary = asyncio.run(
                autotune(load_mission(mission), out, address=sitl.address, robust_samples=0)
            )
        except HexaError as exc:  # reported, and PX4's autotune still flown
            return {"error": str(exc), "flight_s": None, "axes": {}}
        wall = time.monotonic() - t0
    t = summary["timings"]
    res = {
        "flight_s": _r(t.get("campaign_flight_s"), 2),
        "wall_s": _r(wall, 2),
        "verify_flight_s": _r(t.get("verify_flight_s"), 2),
        "phases_s": {k: v for k, v in t.items() if k.endswith("_s")},
        "loop": summary.get("loop"),
        "axes": {},
    }
    for ax, a in summary["axes"].items():
        res["axes"][ax] = axis_figures(
            a.get("params", {}), a.get("verified", {}), out / "verify", ax
        )
        # what the design scored the gains it chose at (the grey box with the noise)
        noisy = a.get("noisy") or {}
        res["axes"][ax]["designed_noisy"] = {k: _r(v, 4) for k, v in noisy.items()}
    # the steps hexagcs flew, for PX4's gains to fly the same
    res["steps"] = {
        ax: {k: a.get("verified", {}).get(k) for k in ("step_deg_s", "noise_cutoff_hz")}
        for ax, a in summary["axes"].items()
    }
    return res


def run_px4(work: Path, speed: float, axes: list[str], steps: dict | None = None) -> dict:
    """PX4's autotune, then the verification hexagcs flew (``steps``: each axis's step
    and the cut-off its noise was measured at, from hexagcs's verification)."""
    steps = steps or {}
    rates = {ax: s["step_deg_s"] for ax, s in steps.items() if s.get("step_deg_s")}
    smooth = {ax: s["noise_cutoff_hz"] for ax, s in steps.items() if s.get("noise_cutoff_hz")}
    with _vehicle(work / "px4-own", speed) as sitl:
        t0 = time.monotonic()
        at = asyncio.run(run_px4_autotune(sitl.address, work / "px4-autotune"))
        wall = time.monotonic() - t0
        flight: dict[str, float] = {}
        try:
            verified = asyncio.run(
                verify(
                    sitl.address, axes, work / "px4-verify", flight=flight, rates=rates,
                    smooth_hz=smooth,
                )
            )  # fmt: skip
            why = None
        except HexaError as exc:  # an axis whose step measured nothing: reported as such
            verified, why = {}, str(exc)
    return {
        "verify_error": why,
        "flight_s": _r(at["flight_s"], 2),
        "wall_s": _r(wall, 2),
        "verify_flight_s": _r(flight.get("flight_s"), 2),
        "tune_s": _r(at["tune_s"], 2),
        "applied": at["applied"],
        "axes": {
            ax: axis_figures(at["after"], verified.get(ax, {}), work / "px4-verify", ax)
            for ax in axes
        },
        "attitude_p": {
            k: v for k, v in at["after"].items() if k.endswith(("ROLL_P", "PITCH_P", "YAW_P"))
        },
    }


def predictions(work: Path, h: dict, a: dict) -> dict:
    """Per axis and tuner the step the verification measured against the one PX4's grey-box
    plant (fitted to hexagcs's campaign) predicts for the gains flown, with the gyro noise
    the step's record carries fed back (:func:`~hexagcs.autopilots.px4.plant.noisy_flown_step`)
    and without (``clean_overshoot_pct``), read through the step's own smoothing."""
    import math

    import numpy as np

    from hexagcs.autopilots.px4.plant import axis_box, flown_step, gyro_noise, noisy_flown_step
    from hexagcs.ident.datafiles import read_campaign

    camp = work / "hexagcs" / "campaign"
    try:
        data, _ = read_campaign(camp)
        params = json.loads((camp / "manifest.json").read_text())["parameters"]
    except (HexaError, OSError, ValueError, KeyError) as exc:
        return {"error": str(exc)}
    rate = float((h.get("loop") or {}).get("rate_hz") or 250.0)
    out: dict = {}
    for ax, (est, _val) in data.items():
        box = axis_box(est, params, ax, rate)
        if box is None:
            continue
        for who, res, vdir in (("hexagcs", h, "verify"), ("px4_autotune", a, "px4-verify")):
            fig = res.get("axes", {}).get(ax, {})
            rel = fig.get("step_dataset")
            root = work / ("hexagcs" if who == "hexagcs" else "") / vdir
            if not rel or not (root / rel).exists() or fig.get("overshoot_pct") is None:
                continue
            z = np.load(root / rel)
            flown = json.loads((root / rel).parent.parent.joinpath("manifest.json").read_text())
            amp = math.radians(fig["step_deg_s"])
            smooth = fig.get("smoothed_hz")
            args = (flown["parameters"], ax, z["t"], z["ref"], amp, smooth)
            noisy = noisy_flown_step(box, *args, gyro_noise(z["t"], z["y"], box.known))
            clean = flown_step(box.continuous, *args, rate_hz=rate)
            out.setdefault(ax, {})[who] = {
                "measured_overshoot_pct": fig["overshoot_pct"],
                "predicted_overshoot_pct": _r(noisy.get("overshoot_pct"), 2),
                "predicted_p10_p90": [_r(noisy.get("overshoot_p10"), 2),
                                      _r(noisy.get("overshoot_p90"), 2)],
                "clean_overshoot_pct": _r(clean.get("overshoot_pct"), 2),
                "gap_pts": _r(fig["overshoot_pct"] - noisy.get("overshoot_pct", math.nan), 2),
                "measured_rise_s": fig.get("rise_s"),
                "predicted_rise_s": _r(noisy.get("rise_s"), 4),
                "gyro_noise_rad_s": _r(noisy["noise_rad_s"], 4),
            }  # fmt: skip
    return out


def goals(h: dict, a: dict) -> dict:
    out: dict = {}
    if h.get("flight_s") and a.get("flight_s"):
        out["flight_ratio"] = _r(h["flight_s"] / a["flight_s"], 3)
        out["flight_met"] = h["flight_s"] <= a["flight_s"]
    for ax, ha in h["axes"].items():
        aa = a["axes"].get(ax, {})
        g: dict = {}
        if ha.get("track_rms_dps") and aa.get("track_rms_dps"):
            g["track_rms_ratio"] = _r(ha["track_rms_dps"] / aa["track_rms_dps"], 3)
            g["track_rms_met"] = ha["track_rms_dps"] <= 0.8 * aa["track_rms_dps"]
        if ha.get("rise_s") and aa.get("rise_s"):
            g["rise_ratio"] = _r(ha["rise_s"] / aa["rise_s"], 3)
            g["rise_met"] = ha["rise_s"] <= 1.1 * aa["rise_s"]
        if ha.get("overshoot_pct") is not None and aa.get("overshoot_pct") is not None:
            g["overshoot_pts_over"] = _r(ha["overshoot_pct"] - aa["overshoot_pct"], 2)
            g["overshoot_met"] = ha["overshoot_pct"] <= aa["overshoot_pct"] + 5.0
        out[ax] = g
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print the JSON object only")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "px4_quadx_fast.toml"))
    ap.add_argument("--speed", type=float, default=SPEED, help="PX4_SIM_SPEED_FACTOR")
    args = ap.parse_args()
    if not os.environ.get(ENV_VAR):
        print(f"error: {ENV_VAR} is not set (the path of PX4's SITL launcher run-px4)")
        return 2
    work = Path(tempfile.mkdtemp(prefix="px4-autotune-bench-"))
    h = run_hexagcs(work, Path(args.mission), args.speed)
    try:
        a = run_px4(work, args.speed, list(h["axes"]) or ["roll", "pitch", "yaw"], h.get("steps"))
    except HexaError as exc:
        a = {"error": str(exc), "flight_s": None, "axes": {}}
    result = {
        "hexagcs": h,
        "px4_autotune": a,
        "speed": args.speed,
        "mission": Path(args.mission).name,
        "load_avg": [round(x, 2) for x in os.getloadavg()],
        "work_dir": str(work),
        "goals": goals(h, a),
        "grey_box_prediction": predictions(work, h, a),
    }
    print(json.dumps(result, indent=None if args.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
