"""Gyro filters and gains from one flight, against the vehicle's defaults, with motor
vibration on.

``--vehicle arducopter`` (``$HEXAGCS_ARDUCOPTER``, ArduPilot's hexarotor SITL): two fresh
vehicles with motor vibration (:data:`ARDUCOPTER_VIBRATION`), one after the other:

(a) the defaults, no notch, ArduPilot's AutoTune (as ``benchmarks/arducopter_autotune.py``
    flies it), then the verification flight with the gyro logged fast;
(b) ``hexagcs autotune --filters MISSION``: filters and gains from the identification
    flight, uploaded together, and its verification flight.

``--vehicle hexa-sitl`` (the fast variant): hexa-sitl with :data:`HEXA_VIBRATION`, the smoke
mission's roll; (a) is ``hexagcs autotune`` without filters (hexa-sitl has no AutoTune).

Per run and axis from the verification flight: the largest motor-harmonic peak post-filter
relative to pre-filter (dB, ``harmonic_db``; the least attenuated harmonic), the D-term noise
(RMS of the D term above 20 Hz in hover, on the batches clear of the steps and doublets and the
second after each, :func:`dterm_figure`: the logged PIDR/PIDP/PIDY.D where
the log has them, else the D term of the logged post-filter gyro; ``dterm_noise_pre`` beside
it, the D term of the pre-filter gyro through the flown filters, as a cross-check), the phase margin as flown (designed with
the filters in the loop for (b); for (a) the margin of the gains on the identified model is
not known: null), rise and overshoot. Then the goals for (b): every harmonic ≥ 30 dB below
its pre-filter level, D-term noise ≤ half of (a)'s, phase margin ≥ 45°, rise within 1.1× of
(a)'s with overshoot no higher, the predicted post-filter spectrum within 3 dB of the
measured one at each peak, and no flight beyond the identification and the verification.
Prints one JSON object ending with ``goals`` (figure, limit, met).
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

from hexagcs.campaigns.mission import load_mission  # noqa: E402
from hexagcs.tune.autotune import autotune, measure_filters, verify  # noqa: E402

#: ArduCopter SITL's motor vibration: gyro noise at the motors' rate and harmonics.
ARDUCOPTER_VIBRATION = {
    # ArduPilot's SITL: a sine at the motors' rate, SIM_VIB_MOT_MAX Hz at full throttle,
    # of amplitude SIM_GYR1_RND (deg/s), with the harmonics SIM_VIB_MOT_HMNC
    "SIM_GYR1_RND": 1.0,
    "SIM_VIB_MOT_MAX": 250.0,
    "SIM_VIB_MOT_MULT": 1.0,
    "SIM_VIB_MOT_HMNC": 3.0,  # the fundamental and the second harmonic
    "SIM_VIB_FREQ_X": 0.0,
    "SIM_VIB_FREQ_Y": 0.0,
    "SIM_VIB_FREQ_Z": 0.0,
}
#: hexa-sitl's: the rotors' fundamental and second harmonic, ArduPilot's low-pass.
HEXA_VIBRATION = {
    "SIM_VIB_MOT_MAX": 20.0,
    "SIM_VIB_MOT_HMNC": 3,
    "SIM_VIB_MOT_MULT": 0.7,
    "INS_GYRO_FLT_ORD": 2,
}
SMOKE = ROOT / "missions" / "smoke.toml"


def _r(x, p=3):
    return None if x is None else round(float(x), p)


def figures(summary_axes: dict, verified: dict, filt_verified: dict, axes: list[str]) -> dict:
    """Per axis: harmonic_db, dterm_noise, pm_deg, rise_s, overshoot_pct."""
    motor = [p for p in filt_verified.get("peaks", []) if p["kind"].startswith("motor harmonic")]
    worst = max((-p["attenuation_db"] for p in motor), default=None)
    out = {}
    for ax in axes:
        v = verified.get(ax, {})
        dn = (filt_verified.get("dterm_noise") or {}).get(ax) or {}
        a = summary_axes.get(ax, {})
        noise, where = dterm_figure(dn)
        out[ax] = {
            "harmonic_db": _r(worst, 1),
            "dterm_noise": _r(noise, 6),
            "dterm_noise_from": where,
            "dterm_noise_pre": _r(dn.get("from_pre_filter_gyro"), 6),
            "pm_deg": _r((a.get("margins") or {}).get("flown_pm_deg"), 1),
            "rise_s": _r(v.get("rise_s"), 4),
            "overshoot_pct": _r(v.get("overshoot_pct"), 2),
        }
    return out


def dterm_figure(dn: dict) -> tuple[float | None, str]:
    """The D-term noise to compare and where it came from: the logged D term where the log
    has it, else the D term of the logged post-filter gyro."""
    if dn.get("logged"):
        return dn["logged"], "logged D"
    return dn.get("from_post_filter_gyro"), "post-filter gyro"


def goals(a: dict, b: dict, axes: list[str], checks: list, extra_flights: int) -> list[dict]:
    out = []

    def goal(figure, value, limit, met):
        out.append({"figure": figure, "value": value, "limit": limit, "met": bool(met)})

    for ax in axes:
        fa, fb = a["axes"][ax], b["axes"][ax]
        h = fb["harmonic_db"]
        goal(f"{ax} harmonic post vs pre (dB)", h, "<= -30", h is not None and h <= -30)
        na, nb = fa["dterm_noise"], fb["dterm_noise"]
        goal(f"{ax} D-term noise (b)/(a)", _r(nb / na, 3) if na and nb else None, "<= 0.5",
             bool(na and nb and nb <= 0.5 * na))  # fmt: skip
        pm = fb["pm_deg"]
        goal(f"{ax} phase margin (deg)", pm, ">= 45", pm is not None and pm >= 45)
        ra, rb = fa["rise_s"], fb["rise_s"]
        goal(f"{ax} rise (b)/(a)", _r(rb / ra, 3) if ra and rb else None, "<= 1.1",
             bool(ra and rb and rb <= 1.1 * ra))  # fmt: skip
        oa, ob = fa["overshoot_pct"], fb["overshoot_pct"]
        goal(f"{ax} overshoot (b) - (a) (points)", _r(ob - oa, 2) if None not in (oa, ob) else None,
             "<= 0", None not in (oa, ob) and ob <= oa)  # fmt: skip
    worst = max((abs(c["difference_db"]) for c in checks), default=None)
    goal(
        "prediction at the peaks (dB, worst)",
        _r(worst, 2),
        "<= 3",
        worst is not None and worst <= 3,
    )
    goal(
        "flights beyond identification and verification", extra_flights, "== 0", extra_flights == 0
    )
    return out


def run_hexagcs(out: Path, mission, address: str, filters: bool) -> dict:
    t0 = time.monotonic()
    summary = asyncio.run(
        autotune(mission, out, address=address, robust_samples=0, filters=filters)
    )
    wall = time.monotonic() - t0
    filt = summary.get("filters") or {}
    verified = {ax: a.get("verified", {}) for ax, a in summary["axes"].items()}
    if not filters:
        tunes = {
            ax: _Tune(a.get("params", {}), a.get("kd", 0.0)) for ax, a in summary["axes"].items()
        }
        filt = {"verified": measure_filters(out / "verify", _profile(address), {}, tunes)}
    steps = sum(a.get("verified", {}).get("step_flights", 1) - 1 for a in summary["axes"].values())
    return {"summary": summary, "filters": filt, "verified": verified, "wall_s": wall,
            "extra_flights": steps}  # fmt: skip


class _Tune:
    """What the measurement needs of a tune: its parameters and its KD."""

    def __init__(self, params: dict, kd: float) -> None:
        self.params, self.kd = params, float(kd)


def _profile(address: str):
    from hexagcs.tune.autotune import vehicle_profile

    return asyncio.run(vehicle_profile(address))


async def _set(address: str, params: dict) -> None:
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        report = await v.param.upload(params)
        if not report.ok:
            raise SystemExit(f"vibration not set: {report.as_dict()}")
    finally:
        await v.close()


def hexa(work: Path, axes: list[str]) -> dict:
    from hexagcs.localsitl import LocalSitl

    text = SMOKE.read_text()
    extra = "".join(f"{k} = {v:g}\n" for k, v in HEXA_VIBRATION.items())
    path = work / "smoke_vib.toml"
    path.write_text(text.replace("LAND_SPEED = 1.0\n", "LAND_SPEED = 1.0\n" + extra))
    runs = {}
    # (a) logs the gyro fast through its mission: the verification flight keeps it
    path_a = work / "smoke_vib_log.toml"
    path_a.write_text(path.read_text().replace(extra, extra + "INS_RAW_LOG_OPT = 8\n"))
    for name, filters, mpath in (("a", False, path_a), ("b", True, path)):
        sitl = LocalSitl(speedup="max", state_dir=work / f"vehicle-{name}", seed=3)
        sitl.start()
        try:
            address = asyncio.run(sitl.wait_ready())
            runs[name] = run_hexagcs(work / name, load_mission(mpath), address, filters)
        finally:
            sitl.stop()
    return runs


def a_from(directory: Path, axes: list[str]) -> dict:
    """Run (a) read back from a directory an earlier run kept (``a-verify``: its
    verification campaign, whose manifest holds AutoTune's gains)."""
    import math

    from hexagcs.autopilots import ArduCopter
    from hexagcs.tune.autotune import STEP_DEG_S, step_from_dataset

    where = directory / "a-verify"
    params = json.loads((where / "manifest.json").read_text())["parameters"]
    verified = {}
    for ax in axes:
        path = where / "datasets" / f"{ax}_step_up.npz"
        verified[ax] = (
            step_from_dataset(path, None, math.radians(STEP_DEG_S)) if path.exists() else {}
        )
    codes = {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"}
    tunes = {ax: _Tune(params, params.get(f"ATC_RAT_{codes[ax]}_D", 0.0)) for ax in axes}
    return {"summary": {"axes": {}}, "verified": verified, "extra_flights": 0,
            "filters": {"verified": measure_filters(where, ArduCopter(), {}, tunes)}}  # fmt: skip


def arducopter(work: Path, axes: list[str], mission: Path, speedup: float,
               a_dir: Path | None = None) -> dict:  # fmt: skip
    from arducopter import ArduCopterSitl

    from hexagcs.tune.ardupilot_autotune import run_ardupilot_autotune

    runs = {}
    if a_dir is not None:
        runs["a"] = a_from(a_dir, axes)
    else:
        runs["a"] = _run_a(work, axes, speedup, ArduCopterSitl, run_ardupilot_autotune)
    with ArduCopterSitl(work / "sitl-b", speedup) as sitl:
        asyncio.run(_set(sitl.address, ARDUCOPTER_VIBRATION))
        runs["b"] = run_hexagcs(work / "b", load_mission(mission), sitl.address, True)
    return runs


def _run_a(work: Path, axes: list[str], speedup: float, sitl_class, run_ardupilot_autotune) -> dict:
    with sitl_class(work / "sitl-a", speedup) as sitl:
        asyncio.run(_set(sitl.address, ARDUCOPTER_VIBRATION))
        at = asyncio.run(run_ardupilot_autotune(sitl.address, work / "a-autotune", axes))
        after = at["after"]
        tunes = {ax: _Tune(after, after.get(f"ATC_RAT_{c}_D", 0.0))
                 for ax, c in (("roll", "RLL"), ("pitch", "PIT"), ("yaw", "YAW")) if ax in axes}  # fmt: skip
        flight: dict = {}
        verified = asyncio.run(verify(sitl.address, axes, work / "a-verify", flight=flight,
                                      gyro_log=True))  # fmt: skip
        prof = _profile(sitl.address)
        return {"summary": {"axes": {}}, "verified": verified, "extra_flights": 0,
                "filters": {"verified": measure_filters(work / "a-verify", prof, {}, tunes)}}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=("arducopter", "hexa-sitl"), default="arducopter")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "arducopter_hexa.toml"))
    ap.add_argument("--axes", default="roll,pitch,yaw")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--a-from", type=Path, metavar="DIR",
                    help="take run (a) from DIR/a-verify, kept from an earlier run")  # fmt: skip
    ap.add_argument("--keep", type=Path, metavar="DIR", help="keep the runs' directories here")
    ap.add_argument("--json", action="store_true", help="print JSON (the only output)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="hexagcs-filters-") as tmp:
        work = Path(tmp) if args.keep is None else args.keep
        work.mkdir(parents=True, exist_ok=True)
        if args.vehicle == "hexa-sitl":
            axes = ["roll"]
            runs = hexa(work, axes)
            vibration = HEXA_VIBRATION
        else:
            axes = args.axes.split(",")
            runs = arducopter(work, axes, Path(args.mission), args.speedup, args.a_from)
            vibration = ARDUCOPTER_VIBRATION
        result = {"vehicle": args.vehicle, "vibration": vibration, "axes": axes}
        for name, r in runs.items():
            fv = r["filters"].get("verified", {})
            result[name] = {
                "axes": figures(r["summary"]["axes"], r["verified"], fv, axes),
                "peaks": fv.get("peaks", []),
                "filter_changes": (r["filters"].get("design") or {}).get("changes", []),
                "wall_s": _r(r.get("wall_s"), 1),
                "error": r["filters"].get("error") or fv.get("error"),
            }
        checks = (runs["b"]["filters"].get("verified") or {}).get("prediction_check", [])
        result["b"]["prediction_check"] = checks
        result["load_average"] = os.getloadavg()
        result["goals"] = goals(result["a"], result["b"], axes, checks, runs["b"]["extra_flights"])
    print(json.dumps(result, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
