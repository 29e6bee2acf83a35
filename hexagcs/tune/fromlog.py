"""``hexagcs tune --log FLIGHT.ulg|.bin`` without a model: identify, then design, per axis.

For each axis (``--axis``, else every axis the log excites) the log is cut as ``hexagcs
ident`` cuts it (:func:`hexagcs.logfiles.ident.prepare_axis`: the autopilot's rate
controller output in, the body rate out, estimation and validation stretches, the log's
low-pass and resampling), identified with every default structure, and the best model
(identification's own choice, as ``ident`` marks it) is designed on exactly as ``hexagcs
tune MODEL.json`` designs (:func:`hexagcs.tune.cli.tune_plant`): the pole pair chosen as
autotune chooses it unless ``--pole`` gives one, and autotune's gates (the model's
validation fit, the sign and range of every gain, a flown step that rises), which
``--strict`` turns into a refusal. The autopilot, its loop rate and what its rate
controller keeps besides P, I and D (integrator limit, feed-forward, PX4's D-term filter)
come from the log's parameters (the autopilot's profile says which), unless an option
gives them; the gains are that autopilot's parameters (PX4's ``MC_ROLLRATE_K/P/I/D``…).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from hexagcs import jsontext
from hexagcs.autopilots import log_profile
from hexagcs.errors import RefusedError, UsageError
from hexagcs.tune.gains import axis_name

#: Low-pass (Hz) of the data a design is identified from, per axis: the band autotune's
#: campaigns identify in (the missions' ``filter_hz``: ``missions/px4_quadx.toml``).
DESIGN_CUTOFF_HZ = {"roll": 20.0, "pitch": 20.0, "yaw": 10.0}
#: ... and their rate (Hz), the missions' ``rate_hz``.
DESIGN_RATE_HZ = 100.0
#: What the log says of the rate controller, as :func:`hexagcs.tune.cli.tune_plant`'s
#: options name it (the profile's ``controller_settings`` keys → option).
_OPTION_OF = {"imax": "imax", "ff": "ff", "dgyro_cutoff_hz": "dgyro"}


def _axis_args(args: argparse.Namespace, profile, params: dict[str, float], loop, axis: str):
    """The options for ``axis``: the user's, and where they gave none, the log's."""
    from hexagcs.tune.cli import resolve_defaults

    a = argparse.Namespace(**vars(args))
    for key, value in profile.controller_settings(params, axis).items():
        name = _OPTION_OF.get(key)
        if name is not None and getattr(a, name) is None:
            setattr(a, name, value)
    if a.rate is None:
        a.rate = float(loop.rate_hz)
    resolve_defaults(a)
    return a


def _identified(log, axis: str, window):
    """(the axis's data, the identification's result) for one axis of ``log``, identified
    over the band a rate-loop design needs (:data:`DESIGN_CUTOFF_HZ`, at most 0.4 of the
    log's rate, resampled to :data:`DESIGN_RATE_HZ`): ``hexagcs ident``'s defaults for logs
    (5 Hz, 20 Hz) describe the attitude's band, below the crossovers of PX4's rate loops."""
    from hexagcs.ident.pipeline import identify
    from hexagcs.logfiles.ident import low_rate_warning, prepare_axis

    ad = prepare_axis(log, axis, window=window)
    fs = float(ad.aligned.fs)
    wanted = DESIGN_CUTOFF_HZ.get(axis, DESIGN_CUTOFF_HZ["roll"])
    ad.cutoff_hz = min(wanted, round(0.4 * fs, 3))
    ad.resample_hz = DESIGN_RATE_HZ if fs > DESIGN_RATE_HZ * 1.01 else None
    slow = low_rate_warning(log, ad.choice, fs, wanted)
    if slow and slow not in ad.warnings:
        ad.warnings.append(slow)
    r = identify(ad.est, validation=ad.val, cutoff_hz=ad.cutoff_hz, resample_hz=ad.resample_hz)
    return ad, r


def run_from_log(args: argparse.Namespace) -> int:
    """``hexagcs tune --log FLIGHT`` with no MODEL_JSON (see the module's docstring)."""
    from hexagcs.continuous import as_continuous
    from hexagcs.ident.errors import IdentError
    from hexagcs.ident.modelfile import save_model, to_summary_dict
    from hexagcs.logfiles import kind_of, load
    from hexagcs.logfiles.flightlog import LogError
    from hexagcs.logfiles.ident import default_axes, log_types
    from hexagcs.logfiles.windows import parse_window
    from hexagcs.tune.cli import text, tune_plant, write_outputs

    path = Path(args.log)
    kind = kind_of(path)
    profile = log_profile(kind)
    model = profile.loop_model()
    if args.autopilot is not None and args.autopilot != model.cli_name:
        raise UsageError(
            f"{path.name} is a log of {profile.name} (--autopilot {model.cli_name}), "
            f"not of --autopilot {args.autopilot}"
        )
    args.autopilot = model.cli_name
    log = load(path, log_types(kind, []))
    window = parse_window(args.window) if args.window else None
    axes = [axis_name(args.axis)] if args.axis else default_axes(log)
    if args.kp is not None and len(axes) > 1:
        raise UsageError("--kp is one axis's gain: give --axis with it")
    tuned, idents, warnings = [], [], []
    for axis in axes:
        try:
            ad, r = _identified(log, axis, window)
        except (LogError, IdentError) as exc:
            if len(axes) == 1:
                raise
            # as hexagcs ident does: the other axes are tuned, this one says why not
            warnings.append(f"{axis}: not tuned ({str(exc).removeprefix(f'{path.name}: ')})")
            continue
        warnings += ad.warnings
        best = _design_model(r)
        if best is None:
            raise UsageError(f"{path.name}: {axis}: no identified model has a continuous "
                             "form to design on")  # fmt: skip
        if best is not r.best:
            warnings.append(f"{axis}: designed on {best.name}, the best-fitting model with a "
                            f"continuous form ({r.best.name} has none)")  # fmt: skip
        t0 = float(ad.plan.est.t0)
        params = {n: v for n in log.params if (v := log.param_at(n, t0)) is not None}
        loop = profile.logged_loop(profile.tuning_loop(params), _logged_loop_hz(profile, ad))
        a = _axis_args(args, profile, params, loop, axis)
        plant = as_continuous(best.continuous)
        try:
            t = tune_plant(a, plant, axis, best.fit_sim)
        except (RefusedError, UsageError) as exc:
            if len(axes) == 1 or args.strict:
                raise
            # the other axes are tuned; this one says why not (--strict refuses them all)
            warnings.append(f"{axis}: not tuned ({exc})")
            continue
        ident = {
            "model": {"name": best.name, **to_summary_dict(best)},
            "input": ad.choice.input.label,
            "output": ad.choice.output.label,
            "fs": ad.aligned.fs,
            "estimation": [ad.plan.est.t0, ad.plan.est.t1],
            "validation": [ad.plan.val.t0, ad.plan.val.t1] if ad.val is not None else None,
        }
        t.res["identified"] = ident
        tuned.append(t)
        idents.append((axis, best))
    if not tuned:
        raise LogError(f"{path.name}: no axis could be tuned: " + "; ".join(warnings))
    written = write_outputs(args, tuned)
    if args.out:
        for axis, best in idents:
            written.append(str(save_model(Path(args.out) / "models" / f"{axis}.json", best)))
    warnings = list(dict.fromkeys(warnings))
    if args.json:
        print(
            jsontext.dumps(
                {
                    "log": {"file": path.name, "autopilot": log.provenance.describe()},
                    "axes": [t.res for t in tuned],
                    "warnings": warnings,
                    "files": written,
                }
            )
        )
        return 0
    print(f"{path.name}: {log.provenance.describe()}")
    for w in warnings:
        print(f"warning: {w}")
    for t in tuned:
        idt = t.res["identified"]
        fit = idt["model"].get("fit_sim")
        print(
            f"\n{t.axis}: {idt['input']} → {idt['output']} at {idt['fs']:.4g} Hz, "
            f"identified {idt['model']['name']} (validation fit "
            + (f"{fit:.1f} %" if fit is not None and math.isfinite(fit) else "none")
            + ")"
        )
        print(("\n".join([t.chosen, ""]) if t.chosen else "") + text(t, []))
    for w in written:
        print(f"wrote {w}")
    return 0


def _design_model(result):
    """Identification's choice, or where it has no continuous form (a discrete pole on the
    negative real axis) the best-fitting model that has one; None without any."""
    others = sorted(
        (m for m in result.models if m is not result.best),
        key=lambda m: -(m.fit_sim if m.fit_sim is not None else -math.inf),
    )
    return next((m for m in (result.best, *others) if m.continuous is not None), None)


def _logged_loop_hz(profile, ad) -> list[float]:
    """The rate the log holds the rate controller's output at, where it logs it at the
    loop's own rate (the profile says when: PX4's system-identification or high-rate
    logging); otherwise nothing, and the loop rate is the parameters'."""
    # the median interval of the records, to the millihertz: not the float noise of its mean
    return [round(float(ad.aligned.input_hz), 3)] if profile.logs_loop_rate(ad.params) else []
