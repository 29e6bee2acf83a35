"""The ``hexagcs ident`` sub-command: identify models from logged input–output data."""

from __future__ import annotations

import argparse
from pathlib import Path

from hexagcs import jsontext
from hexagcs.errors import UsageError
from hexagcs.ident import structures
from hexagcs.ident.batch import AxisJob, identify_axes
from hexagcs.ident.datafiles import AXES, read_campaign, read_data
from hexagcs.ident.modelfile import save_model, to_summary_dict
from hexagcs.ident.orders import CRITERIA
from hexagcs.ident.pipeline import (
    DISTURBANCE_WARN,
    IdentResult,
    disturbance_of,
    disturbance_warning,
)
from hexagcs.ident.preprocess import check_same_rate
from hexagcs.ident.validate import INITIAL_TEXT
from hexagcs.workers import worker_count

#: File suffixes read as flight logs of other autopilots (hexagcs.logfiles).
LOG_SUFFIXES = (".bin", ".ulg")


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``ident`` sub-command to the main parser's sub-parsers."""
    p = subparsers.add_parser(
        "ident",
        help="identify attitude-rate models from input-output data",
        description="Estimate ARX, ARMAX, OE, BJ or process models from a .csv/.npz file "
        "with columns t, u, y, from a campaign directory (datasets/<axis>_est.npz, "
        "<axis>_val.npz), or from a flight log of ArduPilot (.bin) or PX4 (.ulg). Without "
        "validation data the record is split 2/3 : 1/3.",
    )
    p.add_argument("data", metavar="DATA",
                   help=".csv or .npz file, a campaign directory, or a .bin/.ulg flight log")  # fmt: skip
    p.add_argument("--structure", choices=(*structures.names(), "all"),
                   help="model structure (default: arx, armax, oe and process)")  # fmt: skip
    p.add_argument("--orders", nargs="+", metavar="N",
                   help="orders in MATLAB's order: arx NA NB NK, armax NA NB NC NK, oe NB NF NK, "
                   "bj NB NC ND NF NK, process TYPE (e.g. P2D); default: chosen by --criterion")  # fmt: skip
    p.add_argument("--validate", metavar="FILE", help="validation data (.csv or .npz)")
    p.add_argument("--out", metavar="REPORT_DIR", help="write report.md, figures and model files")
    p.add_argument("--axis", choices=AXES, help="axis of the data (sets the default low-pass)")
    p.add_argument("--cutoff", type=float, metavar="HZ",
                   help="low-pass cut-off (default 5 Hz, yaw 2 Hz; 0 for none)")  # fmt: skip
    p.add_argument("--resample", type=float, metavar="HZ",
                   help="after the low-pass, resample to this rate (e.g. 20 Hz for a 5 Hz "
                   "cut-off: closed-loop ARX estimates on heavily oversampled data are biased)")  # fmt: skip
    p.add_argument("--no-prepare", action="store_true", help="neither detrend nor filter")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="axes identified in parallel processes (default: one per core)")  # fmt: skip
    p.add_argument("--k", type=int, default=5, metavar="K", help="prediction horizon (default 5)")
    p.add_argument("--criterion", choices=CRITERIA, default="sim",
                   help="order selection: sim (validation simulation fit, default), pred (5-step "
                   "prediction fit), aic, fpe or bic (use these for unstable plants)")  # fmt: skip
    p.add_argument("--detrend", choices=("auto", "constant", "linear", "none"), default="auto",
                   help="remove means, lines, or nothing before filtering; auto (default): "
                   "nothing for campaign datasets (flown from trimmed hover), means otherwise")  # fmt: skip
    p.add_argument("--window", metavar="T0:T1",
                   help="flight log: identify from this stretch (s since boot) only")  # fmt: skip
    p.add_argument("--input", metavar="FIELD",
                   help="flight log: the model input, e.g. RATE.ROut or vehicle_torque_setpoint.xyz[0]")  # fmt: skip
    p.add_argument("--output", metavar="FIELD",
                   help="flight log: the model output, e.g. RATE.R or vehicle_angular_velocity.xyz[0]")  # fmt: skip
    p.set_defaults(func=run)
    return p


def _orders(args: argparse.Namespace) -> tuple[str | list[str] | None, list | None]:
    structure = None if args.structure in (None, "all") else args.structure
    if args.orders and structure is None:
        raise UsageError("--orders needs a single --structure")
    if args.k < 1:
        raise UsageError("--k must be at least 1")
    if args.resample is not None and not args.resample > 0:
        raise UsageError("--resample takes a positive rate in Hz")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    names = structures.get(structure).order_names if args.orders else ()
    if names:
        if len(args.orders) != len(names):
            raise UsageError(f"--orders for {structure} takes {' '.join(n.upper() for n in names)}")
        if not all(o.isdigit() for o in args.orders):
            raise UsageError("--orders takes non-negative integers")
    return structure, args.orders


def _fit_text(m) -> str:
    """The fits of one model; an unstable one says so and how it was judged."""
    text = (f"fit sim {m.fit_sim:6.1f} %  pred({m.k_pred}) {m.fit_pred:6.1f} %  "
            f"est {m.fit_est:6.1f} %")  # fmt: skip
    if m.diverges:
        return text + "  (unstable: its simulation diverges, fits over 2 s windows)"
    if m.unstable:
        return text + "  (unstable)"
    return text


def _print_text(results: list[IdentResult]) -> None:
    for r in results:
        how = {m.fit_initial for m in r.models if m.fit_initial}
        print(f"{r.axis or 'data'}: {r.est.N} estimation / {r.val.N} validation samples, "
              f"Ts {r.est.Ts:.6g} s" + "".join(f"; {INITIAL_TEXT[h]}" for h in sorted(how)))  # fmt: skip
        for m in r.models:
            mark = "*" if m is r.best else " "
            line = f" {mark} {m.name:<18} {_fit_text(m)}"
            if m.continuous is not None:
                c = m.continuous
                num = " ".join(f"{v:.4g}" for v in c.num)
                den = " ".join(f"{v:.4g}" for v in c.den)
                line += f"  G(s) = [{num}]/[{den}]" + (f" delay {c.delay:.4g} s" if c.delay else "")
            if m.name in r.truth:
                tc = r.truth[m.name]
                line += f"  vs truth {tc.mag_max_db:.2f} dB / {tc.phase_max_deg:.1f} deg"
            print(line)
            note = r.unstable_notes.get(m.name)
            if note:
                print(f"     {note}")
        if r.choice:
            print(f"  chosen: {r.choice['reason']}")
        dist = disturbance_of(r)
        if dist["share"] is not None:
            lo, hi = dist["band_hz"]
            print(f"  disturbance: {100 * dist['share']:.0f} % of the output's variance in "
                  f"{lo:g}-{hi:g} Hz not explained by the {dist['against']}")  # fmt: skip
            if dist["share"] > DISTURBANCE_WARN:
                print(f"  warning: {disturbance_warning(r.axis or 'data', dist)}")


def run(args: argparse.Namespace) -> int:
    """Run the sub-command; errors are raised as HexaError subclasses."""
    structure, orders = _orders(args)
    path = Path(args.data)
    kw = dict(structure=structure, orders=orders, k_pred=args.k, criterion=args.criterion,
              prepare_data=not args.no_prepare, cutoff_hz=args.cutoff,
              resample_hz=args.resample,
              detrend=None if args.detrend == "none" else args.detrend)  # fmt: skip
    if path.suffix.lower() in LOG_SUFFIXES:
        if args.validate:
            raise UsageError("--validate applies to .csv/.npz data, not to a flight log")
        from hexagcs.logfiles.ident import run as run_log

        return run_log(args, kw, _print_text)
    if args.window or args.input or args.output:
        raise UsageError("--window, --input and --output apply to flight logs (.bin, .ulg)")
    truths: dict = {}
    if path.is_dir():
        if args.validate:
            raise UsageError("--validate applies to a single data file, not a campaign directory")
        sets, truths = read_campaign(path, (args.axis,) if args.axis else None)
        jobs = [AxisJob(est, val, truths.get(ax)) for ax, (est, val) in sets.items()]
    else:
        data = read_data(path, args.axis)
        val = read_data(args.validate, args.axis) if args.validate else None
        if val is not None:
            check_same_rate(data, val)
        jobs = [AxisJob(data, val)]
    out = Path(args.out) if args.out else None
    workers = args.jobs if args.jobs is not None else worker_count(len(jobs))
    done = identify_axes(jobs, figures_dir=out, workers=workers, **kw)
    results: list[IdentResult] = [r for r, _ in done]
    if out is not None:
        from hexagcs.ident.report import write_report  # matplotlib only when a report is asked

        report = write_report(results, out, truths, figures=[f for _, f in done])
        for r in results:
            for m in r.models:
                save_model(out / "models" / f"{r.axis or 'data'}_{m.structure}.json", m)
    if getattr(args, "json", False):
        print(jsontext.dumps({
            "models": [to_summary_dict(m) for r in results for m in r.models],
            "choice": {r.axis or "data": r.choice for r in results},
            "disturbance": {r.axis or "data": disturbance_of(r) for r in results},
        }))  # fmt: skip
    else:
        _print_text(results)
        if args.out:
            print(f"report: {report}")
    return 0
