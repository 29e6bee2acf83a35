"""``hexagcs tune``: PID gains by dominant pole placement, checked and written for an autopilot.

hexagcs tune MODEL_JSON --pole=-2+4j [--m 3] ...
hexagcs tune --num B0 B1 ... --den A0 A1 ... --pole=-A+Bj --m M [--delay TD] ...
hexagcs tune MODEL_JSON --pole=-8+6j --autopilot arducopter|px4 --gains FILE

The design and its checks are :func:`hexagcs.tune.pipeline.design_at`, the step of the
pipeline autotune and the terminal UI take when the pole pair is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs import jsontext, paramfile, qgcparams
from hexagcs.autopilots.loops import AUTOPILOTS, LOOP_MODELS, loop_model
from hexagcs.errors import FileFormatError, RefusedError, UsageError
from hexagcs.tune.analysis import StepMetrics
from hexagcs.tune.checks import CheckReport, OnboardLoop, enforce
from hexagcs.tune.controllers import RateController
from hexagcs.tune.dominant_poles import DominantPoleDesign, parse_pole
from hexagcs.tune.gains import DEFAULT_TF, axis_name
from hexagcs.tune.gates import fit_gate, gain_gate, model_fit, step_gate
from hexagcs.tune.margins import Margins
from hexagcs.tune.pipeline import design_at
from hexagcs.tune.plant import Plant, load_model, numerical_trouble
from hexagcs.tune.pole_choice import choose_pole
from sitl.fileio import atomic_write_text

#: Onboard rate-loop rates ``--rate`` accepts: hexa-sitl's lowest SCHED_LOOP_HZ is 20, and
#: 10 kHz is above any autopilot's rate loop (the check flies the step at that rate, so a
#: rate without bound is an allocation without bound).
MIN_RATE_HZ = 10.0
MAX_RATE_HZ = 10_000.0
#: PX4's default IMU_DGYRO_CUTOFF (Hz), the D-term filter ``--dgyro`` assumes without a log.
DGYRO_HZ = 30.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``tune`` sub-command."""
    p = subparsers.add_parser(
        "tune",
        help="PID gains by dominant pole placement (thesis ch. 6)",
        description="Place the dominant closed-loop poles λ, λ̄ with a PID (6.5), pick the "
        "smallest KP that puts every other pole left of s = -m·α, check the loop as it will "
        "fly and write the gains as a .param file.",
    )
    p.add_argument("model", nargs="?", metavar="MODEL_JSON", help="model file from identification")
    p.add_argument("--num", nargs="+", type=float, metavar="B", help="numerator N(s), descending")
    p.add_argument("--den", nargs="+", type=float, metavar="A", help="denominator D(s), descending")
    p.add_argument(
        "--delay", type=float, metavar="TD", help="time delay in s (overrides the model's)"
    )
    p.add_argument(
        "--pole",
        metavar="-A+Bj",
        help="desired pole λ, e.g. --pole=-2+4j (default: chosen as autotune does, the "
        "fastest pair of its grid that keeps the margin and the step as flown)",
    )
    p.add_argument("--m", type=float, default=3.0, help="other poles left of s = -m·α (default 3)")
    p.add_argument("--kp", type=float, help="use this KP instead of the smallest one")
    p.add_argument("--axis", help="roll, pitch or yaw (default: the model's, else roll)")
    p.add_argument(
        "--autopilot",
        choices=AUTOPILOTS,
        help="design for this autopilot's rate controller and write its parameters "
        "(hexa-sitl: .param; arducopter: ATC_RAT_* as .param; px4: MC_*RATE_* in "
        "QGroundControl's format); default hexa-sitl, or the log's autopilot when the "
        "model comes from --log",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="onboard loop rate for the checks (default: the autopilot's, 60 or 400)",
    )
    p.add_argument(
        "--tf",
        type=float,
        default=DEFAULT_TF,
        metavar="S",
        help="derivative filter time constant KD·µ in s (default 2/60)",
    )
    p.add_argument(
        "--imax",
        type=float,
        metavar="LIM",
        help="integrator limit in the output's unit (hexa-sitl %%, ArduPilot IMAX, PX4 "
        "MC_*R_INT_LIM; default: the autopilot's)",
    )
    p.add_argument(
        "--out-max",
        type=float,
        metavar="LIM",
        help="output limit: hexa-sitl ATC_OUT_MAX in %% (100), ArduPilot and PX4 1 (normalised)",
    )
    p.add_argument(
        "--ff", type=float, help="feed-forward gain (arducopter, px4; default 0, or the log's)"
    )
    for flt, what in (("fltt", "target"), ("flte", "error"), ("fltd", "derivative")):
        p.add_argument(
            f"--{flt}",
            type=float,
            metavar="HZ",
            help=f"arducopter: ATC_RAT_*_{flt.upper()}, {what} filter (default: ArduCopter's)",
        )
    p.add_argument(
        "--dgyro",
        type=float,
        metavar="HZ",
        help=f"px4: IMU_DGYRO_CUTOFF, the D-term filter the checks assume (default {DGYRO_HZ:g}, "
        "or the log's)",
    )
    p.add_argument(
        "--sysid", type=int, default=1, help="px4: system id written in the parameter file"
    )
    p.add_argument(
        "--log",
        metavar="FLIGHT",
        help="arducopter/px4: a flight log (.bin/.ulg) of the vehicle; its flown gains are "
        "shown beside the new ones and the model predicts what they did (fit to the rate)",
    )
    p.add_argument(
        "--window",
        metavar="T0:T1",
        help="with --log: the stretch (s since boot) to predict (default: the longest flight)",
    )
    p.add_argument("--spw", type=float, default=1.0, help="derivative set-point weight (default 1)")
    p.add_argument(
        "--spp", type=float, default=1.0, help="proportional set-point weight (default 1)"
    )
    p.add_argument(
        "--step",
        type=float,
        default=20.0,
        metavar="DEG_S",
        help="reference step for the flown check in deg/s (default 20)",
    )
    p.add_argument("--out", metavar="DIR", help="write plots (PNG) and the design (JSON) here")
    p.add_argument(
        "--gains",
        metavar="FILE",
        help="write the gains: a .param file (hexa-sitl, arducopter) or a QGroundControl "
        "parameter file (px4)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse (exit 4, nothing written) when a check warns or a gate autotune holds "
        "fails (model fit, sign and range of every gain, a step that rises)",
    )
    p.set_defaults(func=run)


def _plant(args: argparse.Namespace) -> tuple[Plant, str | None]:
    if args.model and (args.num or args.den):
        raise UsageError("give either MODEL_JSON or --num/--den, not both")
    if args.model:
        plant, axis = load_model(args.model)
    elif args.num and args.den:
        plant, axis = Plant(tuple(args.num), tuple(args.den), 0.0), None
    else:
        raise UsageError("give a MODEL_JSON or both --num and --den")
    why = numerical_trouble(plant)
    if why and args.model:
        raise FileFormatError(f"{args.model}: the model cannot be tuned: {why}")
    if why:
        raise UsageError(f"--num/--den cannot be tuned: {why}")
    if args.delay is not None:
        plant = plant.with_delay(args.delay)
    return plant, axis


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None  # JSON has no inf: null


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(z, dtype=complex)]


def _margins(m: Margins) -> dict:
    return {"gm_db": _finite(m.gm_db), "pm_deg": _finite(m.pm_deg)}


def _step(s: StepMetrics) -> dict:
    return {
        "rise_s": _finite(s.rise_s),
        "overshoot_pct": _finite(s.overshoot_pct),
        "settling_s": _finite(s.settling_s),
    }


def _poly(p: np.ndarray) -> str:
    n = len(p) - 1
    terms = []
    for k, c in enumerate(p):
        power = n - k
        s = "" if power == 0 else "s" if power == 1 else f"s^{power}"
        terms.append(f"{c:.4g}{' ' + s if s else ''}")
    return " + ".join(terms).replace("+ -", "- ")


def _fmt(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j" if z.imag else f"{z.real:.4g}"


def result_dict(
    d: DominantPoleDesign, report: CheckReport, axis: str, params: dict[str, float]
) -> dict:
    """The ``--json`` document (also written to ``--out``)."""
    return {
        "axis": axis,
        "lambda": [d.lam.real, d.lam.imag],
        "m": d.m,
        "KP": d.kp,
        "KI": d.ki,
        "KD": d.kd,
        "poles": _pairs(d.poles),
        "zeros": _pairs(d.zeros),
        "closed_loop": {"num": list(map(float, d.cl_num)), "den": list(map(float, d.cl_den))},
        "pade_order": d.pade_order,
        "margins": _margins(report.designed_margins),
        "step": _step(report.designed_step),
        "intended_step": _step(report.intended_step),
        "flown": {"margins": _margins(report.flown_margins), "step": _step(report.flown_step)},
        "nearest_zeros": [
            {"zero": [z.real, z.imag], "distance": dist} for z, dist in d.nearest_zeros
        ],
        "params": params,
        "warnings": list(report.warnings),
        "notes": list(report.notes),
    }


def _controller_line(loop: OnboardLoop, ctl: RateController | None) -> str:
    return loop_model(loop.autopilot if ctl is None else ctl.autopilot).controller_line(loop, ctl)


def comments(
    d: DominantPoleDesign,
    report: CheckReport,
    axis: str,
    loop: OnboardLoop,
    ctl: RateController | None = None,
) -> list[str]:
    """``#`` lines naming the design at the top of the gains file."""
    pl = d.plant
    dm, fm = report.designed_margins, report.flown_margins
    out = [
        f"hexagcs tune: {axis} rate PID by dominant pole placement (thesis ch. 6)",
        f"model G(s) = ({_poly(pl.N)}) / ({_poly(pl.D)}) * exp(-{pl.delay:g} s)",
        f"lambda = {d.lam.real:g} +/- {d.beta:g}j, m = {d.m:g}: "
        f"KP = {d.kp:.6g}, KI = {d.ki:.6g}, KD = {d.kd:.6g}",
        f"margins designed: GM {dm.gm_db:.1f} dB, PM {dm.pm_deg:.1f} deg; "
        f"as flown at {ctl.rate_hz if ctl else loop.rate_hz:g} Hz: "
        f"GM {fm.gm_db:.1f} dB, PM {fm.pm_deg:.1f} deg",
        f"step designed: rise {report.designed_step.rise_s:.3g} s, overshoot "
        f"{report.designed_step.overshoot_pct:.1f} %; as flown: rise "
        f"{report.flown_step.rise_s:.3g} s, overshoot {report.flown_step.overshoot_pct:.1f} %",
        _controller_line(loop, ctl),
    ]
    out += [f"note: {w}" for w in report.notes]
    out += [f"warning: {w}" for w in report.warnings]
    return out


def text(t: Tuned, written: list[str]) -> str:
    """The design of one axis in words, the files written last."""
    res, d, report = t.res, t.design, t.report
    dm, fm = report.designed_margins, report.flown_margins
    i, ds, fs = report.intended_step, report.designed_step, report.flown_step
    near = ", ".join(f"{_fmt(z)} at {dist:.3g}" for z, dist in d.nearest_zeros) or "none"
    lines = [
        f"axis {res['axis']}  λ = {d.lam.real:g}±{d.beta:g}j  m = {d.m:g}  "
        f"(other poles left of s = {d.boundary:g}; Padé order {d.pade_order})",
        f"KP {d.kp:.5g}   KI {d.ki:.5g}   KD {d.kd:.5g}",
        f"Gc(s) = ({_poly(d.cl_num)}) / ({_poly(d.cl_den)})",
        "poles: " + ", ".join(_fmt(p) for p in d.poles),
        "zeros: " + (", ".join(_fmt(z) for z in d.zeros) or "none"),
        f"zeros nearest λ: {near}",
        f"margins: designed GM {dm.gm_db:.1f} dB, PM {dm.pm_deg:.1f}°; "
        f"as flown at {res['rate_hz']:g} Hz GM {fm.gm_db:.1f} dB, PM {fm.pm_deg:.1f}°",
        "step (λ alone / designed / as flown): "
        f"rise {i.rise_s:.3g} / {ds.rise_s:.3g} / {fs.rise_s:.3g} s, "
        f"overshoot {i.overshoot_pct:.1f} / {ds.overshoot_pct:.1f} / {fs.overshoot_pct:.1f} %, "
        f"settling {i.settling_s:.3g} / {ds.settling_s:.3g} / {fs.settling_s:.3g} s",
        "parameters: " + "  ".join(f"{k} {v:.6g}" for k, v in res["params"].items()),
    ]
    if "log" in res:
        lg = res["log"]
        flown = lg["flown_params"]
        lines.append(
            f"flown in {lg['file']} ({lg['window'][0]:.1f}–{lg['window'][1]:.1f} s): "
            + "  ".join(
                f"{k} {flown[k]:.6g} → {v:.6g}" if k in flown else f"{k} (not logged) → {v:.6g}"
                for k, v in res["params"].items()
            )
        )
        fit = lg["prediction_fit_pct"]
        lines.append(
            "the model with the flown gains predicts the logged rate: fit "
            + (f"{fit:.1f} %" if fit is not None else "none (diverged)")
        )
    lines += [f"note: {w}" for w in report.notes]
    lines += [f"warning: {w}" for w in report.warnings] or ["checks: no warnings"]
    lines += _angle_lines(t.angle)
    lines += [f"wrote {w}" for w in written]
    return "\n".join(lines)


def _loop(args: argparse.Namespace, axis: str) -> OnboardLoop:
    model = loop_model(args.autopilot)
    imax = args.imax if args.imax is not None else model.default_imax(axis)
    return OnboardLoop(
        rate_hz=model.rate_hz if args.rate is None else args.rate,
        out_max=model.out_max if args.out_max is None else args.out_max,
        imax=imax if imax is not None else OnboardLoop.imax,
        tf=args.tf,
        spw=args.spw,
        spp=args.spp,
        step=math.radians(args.step),
        autopilot=model.key,
    )


def _controller(
    args: argparse.Namespace, d: DominantPoleDesign, axis: str, loop: OnboardLoop
) -> RateController:
    model = loop_model(args.autopilot)
    imax = args.imax if args.imax is not None else model.default_imax(axis)
    try:
        return model.controller(
            d.kp,
            d.ki,
            d.kd,
            axis,
            rate_hz=loop.rate_hz,
            out_max=loop.out_max,
            imax=imax,
            ff=args.ff,
            tf=args.tf,
            spw=args.spw,
            spp=args.spp,
            fltt_hz=args.fltt,
            flte_hz=args.flte,
            fltd_hz=args.fltd,
            dgyro_cutoff_hz=args.dgyro,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _write_gains(
    args: argparse.Namespace, params: dict[str, float], lines: list[str], axis: str
) -> None:
    header = loop_model(args.autopilot).gains_header
    if header is not None:
        qgcparams.save(args.gains, params, sysid=args.sysid, header=dict(header), comments=lines)
    else:
        paramfile.save(args.gains, params, lines)


def _flown(args: argparse.Namespace, plant: Plant, axis: str) -> dict:
    """The ``log`` part of the result: the gains flown in the log and the model's
    prediction of what they did."""
    from hexagcs.logfiles.windows import parse_window
    from hexagcs.tune.flown import flown_loop, predict

    readers = [m.cli_name for m in LOOP_MODELS if m.log_kind]
    if not loop_model(args.autopilot).log_kind:
        raise UsageError(f"--log needs --autopilot {' or '.join(readers)}")
    window = parse_window(args.window) if args.window else None
    fl = flown_loop(args.log, axis, args.autopilot, window)
    _, fit = predict(plant, fl)
    return {
        "file": fl.source,
        "window": [float(fl.t[0]), float(fl.t[-1])],
        "flown_params": fl.params,
        "prediction_fit_pct": _finite(fit),
    }


def _settings(args: argparse.Namespace) -> dict[str, float]:
    """What the autopilot's controller keeps besides P, I and D, as the options give it
    (the grid search of :func:`~hexagcs.tune.pole_choice.choose_pole` takes them)."""
    given = {
        "fltt_hz": args.fltt,
        "flte_hz": args.flte,
        "fltd_hz": args.fltd,
        "imax": args.imax,
        "ff": args.ff or None,
    }
    options = {"dgyro_cutoff_hz": args.dgyro}
    for name in loop_model(args.autopilot).tune_options:
        given[name] = options[name]
    return {k: float(v) for k, v in given.items() if v is not None}


def _angle(args: argparse.Namespace, tu, axis: str, plant: Plant):
    """The angle stage on the design (:func:`hexagcs.tune.angle_stage.design_axis`) with
    the autopilot's default angle-loop settings (no vehicle to read them from); None where
    its autopilot has no angle P on ``axis``."""
    from hexagcs.autopilots import profile_by_key
    from hexagcs.tune.angle_stage import design_axis

    if not tu.plant:
        tu = dataclasses.replace(tu, plant=plant.to_dict())
    a = design_axis(tu, profile_by_key(loop_model(args.autopilot).key), {})
    if a is not None:
        a.notes.append(
            "the rate limit and the command's shaping are the autopilot's defaults here: "
            "autotune reads the vehicle's"
        )
    return a


def _angle_lines(a) -> list[str]:
    if a is None:
        return []
    if a.design is None:
        return [f"angle: {a.param} not designed: {a.refused}"]
    d, pred = a.design, a.predicted
    line = (
        f"angle: {a.param} {d.p:.3g} 1/s ({d.bound or 'evaluated'}), GM {d.margins.gm_db:.1f} "
        f"dB, PM {d.margins.pm_deg:.1f}°, crossover {d.crossover:.3g} rad/s; step rise "
        f"{d.step.rise_s:.3g} s, overshoot {d.step.overshoot_pct:.1f} %"
    )
    if pred:
        line += (
            f"; a {a.step_deg:g}° step as flown: rise {pred['rise_s']:.3g} s, overshoot "
            f"{pred['overshoot_pct']:.1f} %"
        )
    return (
        [line] + [f"angle note: {n}" for n in a.notes] + [f"angle warning: {w}" for w in a.warnings]
    )


def _refuse_non_finite(args: argparse.Namespace) -> None:
    # argparse's float() takes "nan" and "inf": as gains or poles they would only surface
    # later as a failed eigenvalue computation.
    for name, value in vars(args).items():
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            shown = " ".join(f"{v:g}" for v in values)
            raise UsageError(f"--{name.replace('_', '-')} must be finite, got {shown}")


@dataclasses.dataclass
class Tuned:
    """One axis designed by :func:`tune_plant`: its result document and what made it."""

    axis: str
    res: dict
    design: DominantPoleDesign
    report: CheckReport
    loop: OnboardLoop
    controller: RateController
    plant: Plant
    chosen: str
    angle: Any = None  # the angle stage's design (hexagcs.tune.angle_stage), if any


def _check_options(args: argparse.Namespace) -> complex | None:
    """The pole pair asked for (None: chosen), after the options that go with it."""
    lam = parse_pole(args.pole) if args.pole is not None else None
    if lam is None and args.kp is not None:
        raise UsageError("--kp needs --pole: the pole chosen without one comes with its KP")
    if args.rate is not None and not (MIN_RATE_HZ <= args.rate <= MAX_RATE_HZ):
        raise UsageError(
            f"--rate must be from {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz (the onboard "
            f"loop rate), got {args.rate:g}"
        )
    return lam


def tune_plant(args: argparse.Namespace, plant: Plant, axis: str, fit: float | None) -> Tuned:
    """Design ``axis`` on ``plant`` as the options say, through autotune's gates: the model's
    validation ``fit`` (None: not known), the sign and range of every gain and a flown step
    that rises; ``--strict`` refuses (RefusedError) where a gate fails or a check warns."""
    lam = _check_options(args)
    loop = _loop(args, axis)
    fit_refusal = fit_gate(fit)
    if args.strict and fit_refusal:
        raise RefusedError(f"design refused (--strict): {axis}: {fit_refusal[0]}")
    chosen = ""
    if lam is None:
        tu, chosen = choose_pole(axis, plant, loop, args.m, args.autopilot, _settings(args))
    else:
        tu = design_at(
            axis,
            plant,
            lam,
            args.m,
            loop,
            kp=args.kp,
            design_plant=loop_model(args.autopilot).design_plant(plant, axis, args.flte),
            controller=lambda d: _controller(args, d, axis, loop),
        )
    d, report, ctl, params = tu.design, tu.check, tu.controller, tu.params
    # ArduCopter's documented ranges too: autotune's grid keeps to them by its margins
    refused = ctl.refusals(axis) + getattr(ctl, "out_of_range", lambda _: [])(axis)
    gates = fit_refusal + gain_gate(d.kp, refused) + step_gate(report.flown_step)
    report = dataclasses.replace(report, warnings=(*gates, *report.warnings))
    enforce(report, args.strict)

    # The outer loop on the closed rate loop just designed; its P goes with the gains.
    angle = _angle(args, tu, axis, plant)
    if angle is not None and angle.design is not None:
        params = {**params, **angle.params}
    res = result_dict(d, report, axis, params)
    if angle is not None:
        res["angle"] = angle.as_dict()
    res["rate_hz"] = ctl.rate_hz
    res["autopilot"] = args.autopilot
    res["gates_failed"] = gates
    if chosen:
        res["pole_choice"] = chosen
    if args.log:
        res["log"] = _flown(args, plant, axis)
    return Tuned(axis, res, d, report, loop, ctl, plant, chosen, angle)


def write_outputs(args: argparse.Namespace, tuned: list[Tuned]) -> list[str]:
    """The gains of every axis in one ``--gains`` file (the design of each named in its
    comments) and, with ``--out``, each axis's plots and ``tune_AXIS.json``; the files
    written."""
    written: list[str] = []
    if args.gains:
        params: dict[str, float] = {}
        lines: list[str] = []
        for t in tuned:
            params.update(t.res["params"])
            lines += comments(t.design, t.report, t.axis, t.loop, t.controller)
        _write_gains(args, params, lines, tuned[0].axis)
        written.append(str(args.gains))
    if args.out:
        from hexagcs.tune.plots import plot_all  # matplotlib only when figures are wanted

        for t in tuned:
            prefix = f"tune_{t.axis}"
            doc = Path(args.out) / f"{prefix}.json"
            try:
                written += [
                    str(p)
                    for p in plot_all(
                        t.design, t.report, t.loop, args.out, prefix, t.controller, t.plant
                    )
                ]
                atomic_write_text(doc, jsontext.dumps(t.res, indent=1) + "\n")
            except OSError as exc:
                raise FileFormatError(f"{args.out}: cannot write: {exc.strerror or exc}") from exc
            written.append(str(doc))
    return written


def resolve_defaults(args: argparse.Namespace) -> None:
    """The defaults of the options a flight log may give instead (autopilot, D-term
    filter, feed-forward), where neither the user nor a log did."""
    if args.autopilot is None:
        args.autopilot = AUTOPILOTS[0]
    if args.dgyro is None:
        args.dgyro = DGYRO_HZ
    if args.ff is None:
        args.ff = 0.0


def run(args: argparse.Namespace) -> int:
    _refuse_non_finite(args)
    if args.model is None and not (args.num or args.den) and args.log:
        from hexagcs.tune.fromlog import run_from_log

        return run_from_log(args)
    resolve_defaults(args)
    plant, model_axis = _plant(args)
    axis = axis_name(args.axis or model_axis or "roll")
    t = tune_plant(args, plant, axis, model_fit(args.model))
    res = t.res
    written = write_outputs(args, [t])
    res["files"] = written
    if args.json:
        print(jsontext.dumps(res))
    else:
        print(("\n".join([t.chosen, ""]) if t.chosen else "") + text(t, written))
    return 0
