"""``hexagcs sim``: a headless flight in-process, summarised on the terminal.

Takes off in ALT_HOLD, flies a roll and a pitch step and a yaw turn, lands, and reports
what happened: hover trim, step responses, limits, timing. No MAVLink involved; it is
the quickest way to see the vehicle model and its flight software at work.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from hexagcs import jsontext
from hexagcs.errors import UsageError
from sitl.flight.modes import ALT_HOLD
from sitl.headless import Scenario, merged_params, run_scenario
from sitl.model.airframe import FRAME_NAMES, FRAME_PRESETS
from sitl.model.plant import Plant, hover_trim


def _sticks(t: np.ndarray) -> np.ndarray:
    s = np.zeros((len(t), 4))
    s[:, 3] = 0.5
    s[(t > 1) & (t < 4), 3] = 0.8  # climb
    # Doublets: each step is followed by its opposite, so the vehicle comes back.
    s[(t >= 8) & (t < 10.5), 0] = 0.8  # roll right 20° …
    s[(t >= 10.5) & (t < 13), 0] = -0.8  # … then left
    s[(t >= 14) & (t < 16.5), 1] = 0.8  # pitch up 20° …
    s[(t >= 16.5) & (t < 19), 1] = -0.8
    s[(t >= 20) & (t < 23), 2] = 0.5  # yaw right 50°/s
    s[t >= 26, 3] = 0.1  # descend and land
    return s


def _step_summary(t, cmd, meas, t0, t1) -> dict[str, float]:
    sel = (t >= t0) & (t < t1)
    target = float(np.max(np.abs(cmd[sel])))
    m = meas[sel] * np.sign(cmd[sel][len(cmd[sel]) // 2] or 1.0)
    peak = float(np.max(m))
    reach = np.nonzero(m >= 0.9 * target)[0]
    return {
        "command": round(math.degrees(target), 2),
        "peak": round(math.degrees(peak), 2),
        "t90_s": round(float(t[sel][reach[0]] - t0), 2) if reach.size else None,
    }


def fly_draw(label: str, gains: str | None, vary: str | None, log: str | None) -> dict:
    """Fly draw ``SEED:INDEX`` of ``hexagcs robust`` again, alone, and return its row.

    The same vehicle, noise and flight as in the robust run (a test holds the two
    together), optionally with the onboard log written.
    """
    from hexagcs.robust.draws import draw, parse_label
    from hexagcs.robust.flight import FlightPlan, plan_scenario, vehicle_params
    from hexagcs.robust.gains import GainsUnderTest, load_gains
    from hexagcs.robust.metrics import flight_metrics
    from hexagcs.robust.spec import load_spec

    seed, index = parse_label(label)
    target = load_gains(gains) if gains else GainsUnderTest("defaults", {})
    items, _ = load_spec(vary)
    d = draw(items, vehicle_params(target.params, {}), seed, index)
    plan = FlightPlan()
    params = {**target.params, **d.values}
    sc = plan_scenario(plan, params, d.sim_seed, Path(log) if log else None)
    res = run_scenario(sc)
    return {
        "draw": d.label,
        "sim_seed": d.sim_seed,
        "values": d.values,
        **flight_metrics(res, plan),
    }


def run(args: argparse.Namespace) -> int:
    if args.draw:
        row = fly_draw(args.draw, args.gains, args.vary, args.log)
        if args.json:
            print(jsontext.dumps(row))
            return 0
        print(f"hexagcs sim: draw {row['draw']} of hexagcs robust")
        for name, value in row["values"].items():
            print(f"  {name:14s} {value:.6g}")
        for key, value in row.items():
            if key not in ("draw", "values"):
                print(f"  {key:22s} {value}")
        return 0
    if args.gains or args.vary:
        raise UsageError("--gains and --vary go with --draw")
    if args.duration < 30:
        raise UsageError("--duration must be at least 30 s (the flight plan takes 30 s)")
    frame = FRAME_NAMES[args.frame]
    overrides = {"FRAME_CLASS": frame, **FRAME_PRESETS[frame]}
    if args.quiet_sensors:
        overrides["SIM_SENS_NOISE"] = 0
    params = merged_params(overrides)
    trim = hover_trim(Plant.from_params(params))
    sc = Scenario(
        duration=args.duration,
        params=overrides,
        seed=args.seed,
        mode=ALT_HOLD,
        sticks=_sticks,
        log_path=Path(args.log) if args.log else None,
    )
    t0 = time.perf_counter()
    r = run_scenario(sc)
    wall = time.perf_counter() - t0
    t = r.t
    alt = -r["z"]
    summary = {
        "frame": args.frame,
        "simulated_s": args.duration,
        "wall_s": round(wall, 3),
        "real_time_factor": round(args.duration / wall, 1),
        "hover": {
            "pwm_us": round(trim.pwm, 1),
            "throttle_pct": round(trim.throttle_pct, 1),
            "rotor_rad_s": round(trim.omega, 1),
            "motor_v": round(trim.voltage, 2),
        },
        "max_altitude_m": round(float(np.max(alt)), 2),
        "roll_step": _step_summary(t, r["roll_cmd"], r["true_roll"], 8, 10.5),
        "pitch_step": _step_summary(t, r["pitch_cmd"], r["true_pitch"], 14, 16.5),
        "yaw_rate_step": _step_summary(t, r["yawrate_cmd"], r["true_r"], 20, 23),
        "landed": bool(r["on_ground"][-1] > 0.5),
        "drift_m": round(float(np.hypot(r["x"][-1], r["y"][-1])), 2),
        "max_pwm_us": round(float(np.max(r.pwm)), 1),
    }
    if args.json:
        print(jsontext.dumps(summary))
        return 0
    h = summary["hover"]
    print(
        f"hexagcs sim: {args.frame}, {args.duration:.0f} s simulated in {wall:.2f} s "
        f"({summary['real_time_factor']:.0f}x real time)"
    )
    print(
        f"  hover trim    {h['pwm_us']} µs ({h['throttle_pct']} %), rotors "
        f"{h['rotor_rad_s']} rad/s at {h['motor_v']} V"
    )
    print(f"  take-off      climbed to {summary['max_altitude_m']} m in ALT_HOLD")
    for key, label in (
        ("roll_step", "roll step"),
        ("pitch_step", "pitch step"),
        ("yaw_rate_step", "yaw rate"),
    ):
        s = summary[key]
        unit = "°/s" if key == "yaw_rate_step" else "°"
        t90 = f"90 % after {s['t90_s']} s" if s["t90_s"] is not None else "never reached 90 %"
        print(f"  {label:13s} {s['command']}{unit} commanded, peak {s['peak']}{unit}, {t90}")
    print(
        f"  landing       {'on the ground' if summary['landed'] else 'still airborne'}, "
        f"{summary['drift_m']} m from the start point"
    )
    if args.log:
        print(f"  log           {args.log}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim", help="fly a headless simulated flight and summarise it", description=__doc__
    )
    p.add_argument("--frame", choices=sorted(FRAME_NAMES), default="hexa")
    p.add_argument("--duration", type=float, default=35.0, help="simulated seconds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log", metavar="FILE", help="write the onboard DataFlash log here")
    p.add_argument("--quiet-sensors", action="store_true", help="sensor noise off")
    p.add_argument(
        "--draw", metavar="SEED:INDEX", help="fly one drawn vehicle of `hexagcs robust` again"
    )
    p.add_argument("--gains", metavar="FILE|DIR", help="with --draw: the gains checked")
    p.add_argument("--vary", metavar="SPEC", help="with --draw: the spread of the robust run")
    p.set_defaults(func=run)
