"""``hexagcs ident FLIGHT.bin|FLIGHT.ulg``: rate models from a real flight's log.

For each axis: the autopilot's input and output fields (:mod:`~hexagcs.logfiles.signals`),
estimation and validation segments (:mod:`~hexagcs.logfiles.windows`), both on one time
base in SI units, then the same identification (``ident.batch.identify_axes``) and report
(``ident.report.write_report``) as a campaign's datasets, with the log's provenance, the
parameters the vehicle flew with and the warnings added to the report.

Warnings say what to change on the vehicle: a log rate too low for the band, low
coherence, a saturated input, closed-loop data only. A log with nothing usable raises a
one-line :class:`~hexagcs.logfiles.flightlog.LogError`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexagcs.autopilots import log_profile
from hexagcs.ident.errors import IdentError
from hexagcs.ident.preprocess import DEFAULT_CUTOFF_HZ, IdData
from hexagcs.logfiles import kind_of
from hexagcs.logfiles.flightlog import FlightLog, LogError, clock_trouble
from hexagcs.logfiles.signals import (
    AXES,
    METHOD,
    Aligned,
    Signal,
    SignalChoice,
    align,
    choose,
)
from hexagcs.logfiles.windows import Plan, Segment, excitation_segments, parse_window, plan

#: The band needs the log rate at least this many times its upper edge.
MIN_RATE_FACTOR = 4.0
#: Below this mean coherence over the band the data carry little of the dynamics.
LOW_COHERENCE = 0.5
#: Share of samples at ±1 (normalised controller output) that makes the input saturated.
SATURATION_SHARE = 0.05
#: Below this validation simulation fit (%) the model is reported as rough.
POOR_FIT = 50.0


@dataclass
class AxisData:
    """One axis ready for identification, and what was decided on the way."""

    axis: str
    choice: SignalChoice
    plan: Plan
    segments: list[Segment]
    est: IdData
    val: IdData | None
    aligned: Aligned
    cutoff_hz: float | None
    resample_hz: float | None
    warnings: list[str] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)


def flown_parameters(log: FlightLog, axis: str, t: float) -> dict[str, float]:
    """The rate-controller and logging parameters of ``axis`` in force at ``t``."""
    names = log_profile(log.kind).flown_param_names(axis)
    return {n: v for n in names if (v := log.param_at(n, t)) is not None}


def _hold_ts(log: FlightLog) -> float:
    """How long the rate controller holds its output: one period of its loop."""
    rate = log.param(log_profile(log.kind).log_loop_rate_param)
    return 1.0 / rate if rate and rate > 0 else 0.0


def _iddata(a: Aligned, name: str, axis: str, hold_ts: float) -> IdData:
    """The aligned window as identification data, timed from its first sample."""
    ts = 1.0 / a.fs
    hold = hold_ts if 0.0 < hold_ts < ts else 0.0
    return IdData(t=np.arange(a.t.size) * ts, u=a.u, y=a.y, Ts=ts, name=name, axis=axis,
                  hold_ts=hold)  # fmt: skip


def low_rate_warning(
    log: FlightLog, choice: SignalChoice, fs: float, band_top: float
) -> str | None:
    """What to change when the log rate ``fs`` is too low for a band up to ``band_top`` Hz."""
    if fs >= MIN_RATE_FACTOR * band_top:
        return None
    topics = sorted({choice.input.topic, choice.output.topic})
    head = (f"{choice.axis}: {' and '.join(topics)} logged at {fs:.3g} Hz, "
            f"too slow for the band up to {band_top:g} Hz (needs at least "
            f"{MIN_RATE_FACTOR * band_top:g} Hz; the rate loop's dynamics reach beyond it): ")  # fmt: skip
    fix = log_profile(log.kind).low_rate_fix(log)
    return head + fix


def saturation_warning(log: FlightLog, choice: SignalChoice, u: np.ndarray) -> str | None:
    """A warning when the normalised controller output sat at ±1 too often."""
    if choice.closed_loop or u.size == 0 or not np.all(np.isfinite(u)):
        return None
    share = float(np.mean(np.abs(u) >= 0.99))
    if share <= SATURATION_SHARE:
        return None
    fix = log_profile(log.kind).saturation_fix
    return (f"{choice.axis}: the input {choice.input.label} sat at ±1 for {100 * share:.0f} % of "
            f"the estimation data: a linear model fits it poorly ({fix})")  # fmt: skip


def closed_loop_warning(log: FlightLog, choice: SignalChoice) -> str | None:
    if not choice.closed_loop:
        return None
    fix = log_profile(log.kind).closed_loop_fix
    return (f"{choice.axis}: only closed-loop data ({choice.input.label} → "
            f"{choice.output.label}): the model is the closed rate loop, not the vehicle; "
            f"for a plant model {fix}")  # fmt: skip


def refusal(message: str, warnings: list[str]) -> str:
    """``message`` with the warnings that explain it (a log too slow, an input saturated),
    on one line: a refusal that drops them leaves its reader without the fix."""
    why = list(dict.fromkeys(w for w in warnings if w))
    return message if not why else f"{message} (warning: {'; warning: '.join(why)})"


def _cutoff(log: FlightLog, axis: str, fs: float, user: float | None) -> tuple[float | None, bool]:
    """The low-pass for this axis and whether the log rate forced it down."""
    if user is not None:
        return user, False
    default = DEFAULT_CUTOFF_HZ.get(axis, 5.0)
    if default > 0.4 * fs:
        return round(0.4 * fs, 3), True
    return None, False


def _refuse_broken_clock(log: FlightLog, choice, window: tuple[float, float] | None) -> None:
    """LogError when the records of the input or output (within ``window``, if given) carry
    time stamps that run backwards or jump by hours: ordering them by time would mix two
    clocks, and no model from them is the vehicle's."""
    for s in (choice.input, choice.output):
        t = log.topic(s.topic).t
        if window is not None:
            t = t[(t >= window[0]) & (t <= window[1])]
        trouble = clock_trouble(t)
        if trouble is None:
            continue
        what, at, backwards = trouble
        todo = (
            "identify from another log: records after the break overlap those before it"
            if backwards
            else f"identify from the records before it: --window T0:T1 with T1 ≤ {at:.3f}"
        )
        raise LogError(f"{log.path.name}: {s.topic} {what}: the log's clock is broken; {todo}")


def prepare_axis(
    log: FlightLog,
    axis: str,
    *,
    window: tuple[float, float] | None = None,
    input: str | None = None,
    output: str | None = None,
    cutoff_hz: float | None = None,
    resample_hz: float | None = None,
) -> AxisData:
    """Choose signals and segments of ``axis`` and cut its estimation/validation data."""
    choice = choose(log, axis, input, output)
    _refuse_broken_clock(log, choice, window)
    p, segs = plan(log, choice, window)
    a = align(log, choice, p.est.t0, p.est.t1)
    hold = _hold_ts(log)
    est = _iddata(a, f"{log.path.name} {p.est.describe()}", axis, hold)
    warnings = list(p.notes)
    val = None
    if p.val is not None:
        av = align(log, choice, p.val.t0, p.val.t1)
        if abs(av.fs - a.fs) <= 1e-3 * a.fs:
            # the same rate within the jitter of the logged times: on the estimation grid
            av = Aligned(av.t, av.u, av.y, a.fs, av.input_hz, av.output_hz, av.u_unit,
                         av.y_unit, av.max_gap)  # fmt: skip
            val = _iddata(av, f"{log.path.name} {p.val.describe()}", axis, hold)
        else:
            warnings.append(f"{axis}: the validation segment is logged at {av.fs:.3g} Hz, the "
                            f"estimation one at {a.fs:.3g} Hz: the estimation data are split "
                            "instead")  # fmt: skip
    cut, forced = _cutoff(log, axis, a.fs, cutoff_hz)
    band_top = cut if cut is not None else DEFAULT_CUTOFF_HZ.get(axis, 5.0)
    if forced:
        band_top = DEFAULT_CUTOFF_HZ.get(axis, 5.0)
    for w in (low_rate_warning(log, choice, a.fs, band_top),
              saturation_warning(log, choice, est.u), closed_loop_warning(log, choice)):  # fmt: skip
        if w:
            warnings.append(w)
    if a.max_gap > max(5.0 / a.fs, 0.25):
        warnings.append(f"{axis}: a gap of {a.max_gap:.2f} s without records in the estimation "
                        "segment; the time base interpolates across it")  # fmt: skip
    eff_cut = cut if cut is not None else DEFAULT_CUTOFF_HZ.get(axis, 5.0)
    if resample_hz is None and a.fs > 8 * eff_cut:
        # closed-loop ARX on data sampled far above the low-pass is biased (docs/identification.md)
        resample_hz = 4 * eff_cut
    return AxisData(axis, choice, p, segs, est, val, a, cut, resample_hz, warnings,
                    flown_parameters(log, axis, p.est.t0))  # fmt: skip


def coherence_warning(log: FlightLog, axis: str, result) -> str | None:
    """A warning when the input–output coherence of the estimation data is low over the band.

    The coherence is averaged over at least 8 segments: with a single segment (a short
    record at the report's default length) it is 1 whatever the data.
    """
    from hexagcs.ident.spectra import coherence, default_nperseg

    est = result.est
    nper = min(default_nperseg(est.N), max(32, est.N // 8))
    f, c = coherence(est.u, est.y, est.fs, nper)
    lo, hi = result.band_hz
    sel = (f >= lo) & (f <= hi)
    if not np.any(sel):
        return None
    mean = float(np.mean(c[sel]))
    if mean >= LOW_COHERENCE:
        return None
    fix = log_profile(log.kind).coherence_fix
    return (f"{axis}: low input–output coherence ({mean:.2f} on average over {lo:g}–{hi:g} Hz): "
            f"the input barely excites the dynamics or noise dominates; {fix}")  # fmt: skip


def default_axes(log: FlightLog) -> list[str]:
    """The axes the log's excitation segments excite; all three without any."""
    excited = {s.axis for s in excitation_segments(log)}
    if None in excited or not excited:
        return list(AXES)
    return [a for a in AXES if a in excited]


def log_types(kind: str, overrides: list[str]) -> list[str]:
    """The message types (or topics) to read from a log of ``kind`` for identification:
    its autopilot's rate-loop signals and those of the ``overrides`` given as signals."""
    profile = log_profile(kind)
    return [*profile.log_types, *(profile.log_type(Signal.parse(t).topic) for t in overrides)]


def log_section(log: FlightLog, axes: list[AxisData], warnings: list[str]) -> list[str]:
    """The report's Markdown section on the log: provenance, signals, segments, parameters."""
    size = log.path.stat().st_size / 1e6 if log.path.exists() else 0.0
    lines = ["## Log", "",
             f"- file: `{log.path.name}` ({log_profile(log.kind).log_format}, "
             f"{size:.1f} MB)",
             f"- autopilot: {log.provenance.describe()}",
             f"- time base: {METHOD}"]  # fmt: skip
    for ad in axes:
        c = ad.choice
        lines.append(f"- {ad.axis}: input `{c.input.label}` ({ad.aligned.u_unit or 'normalised'}) "
                     f"→ output `{c.output.label}` ({ad.aligned.y_unit}), {c.why}; "
                     f"{ad.aligned.fs:.4g} Hz")  # fmt: skip
        lines.append(f"  - estimation: {ad.plan.est.describe()}; validation: "
                     + (ad.plan.val.describe() if ad.val is not None else
                        "the last third of the estimation segment"))  # fmt: skip
        if ad.params:
            lines.append("  - parameters flown: "
                         + ", ".join(f"{k} = {v:.6g}" for k, v in ad.params.items()))  # fmt: skip
    if log.notes:
        lines.append("- reader: " + "; ".join(log.notes))
    lines.append("")
    if warnings:
        lines += ["### Warnings", ""] + [f"- {w}" for w in warnings] + [""]
    return lines


def _insert_section(report: Path, section: list[str]) -> None:
    from sitl.fileio import atomic_write_text

    text = report.read_text(encoding="utf-8").splitlines()
    head, rest = text[:2], text[2:]
    atomic_write_text(report, "\n".join(head + section + rest) + "\n")


def _identify(prepared: list[AxisData], identify_kw: dict, out: Path | None, jobs: int | None,
              name: str, warnings: list[str]):  # fmt: skip
    """``(AxisData, (IdentResult, figures))`` per axis, in order, all axes in one batch (one
    pool of workers), each with its own low-pass and resampling."""
    from hexagcs.ident.batch import AxisJob, identify_axes
    from hexagcs.workers import worker_count

    def job(ad: AxisData) -> AxisJob:
        return AxisJob(ad.est, ad.val, options={"cutoff_hz": ad.cutoff_hz,
                                                "resample_hz": ad.resample_hz})  # fmt: skip

    workers = jobs or worker_count(4 * len(prepared))
    try:
        done = identify_axes([job(ad) for ad in prepared], figures_dir=out, workers=workers,
                             **identify_kw)  # fmt: skip
        return list(zip(prepared, done, strict=True))
    except IdentError as exc:
        if len(prepared) == 1:
            why = [*warnings, *prepared[0].warnings]
            raise LogError(refusal(f"{name}: {prepared[0].axis}: {exc}", why)) from None
    # one axis failed: each on its own, to report the others
    out_list = []
    for ad in prepared:
        try:
            out_list.append((ad, identify_axes([job(ad)], figures_dir=out, workers=workers,
                                               **identify_kw)[0]))  # fmt: skip
        except IdentError as exc:
            warnings += [f"{ad.axis}: skipped ({exc})", *ad.warnings]
    return out_list


def run(args: argparse.Namespace, identify_kw: dict, print_text) -> int:
    """``hexagcs ident`` on a log file (called by ``ident.cli.run``, which passes its
    identification options and its text printer of results)."""
    import sys

    from hexagcs import jsontext
    from hexagcs.ident.modelfile import save_model, to_summary_dict
    from hexagcs.logfiles import load

    path = Path(args.data)
    kind = kind_of(path)
    overrides = [s for s in (args.input, args.output) if s]
    log = load(path, log_types(kind, overrides))
    window = parse_window(args.window) if args.window else None
    axes = [args.axis] if args.axis else default_axes(log)
    prepared: list[AxisData] = []
    skipped: list[str] = []
    reasons: dict[str, str] = {}
    for ax in axes:
        try:
            prepared.append(prepare_axis(log, ax, window=window, input=args.input,
                                         output=args.output, cutoff_hz=args.cutoff,
                                         resample_hz=args.resample))  # fmt: skip
        except (LogError, IdentError) as exc:
            if len(axes) == 1:
                raise
            reasons[ax] = str(exc).removeprefix(f"{path.name}: ")
            skipped.append(f"{ax}: skipped ({reasons[ax]})")
    if not prepared:
        same = {r.replace(ax, "<axis>") for ax, r in reasons.items()}
        why = (next(iter(reasons.values())).replace(axes[0], ", ".join(axes)) if len(same) == 1
               else "; ".join(f"{ax}: {r}" for ax, r in reasons.items()))  # fmt: skip
        raise LogError(f"{path.name}: nothing usable for identification: {why}")
    out = Path(args.out) if args.out else None
    results, figures, used, warnings = [], [], [], list(skipped)
    for ad, (r, figs) in _identify(prepared, identify_kw, out, args.jobs, path.name, warnings):
        best = max((m.fit_sim for m in r.models if m.fit_sim is not None and np.isfinite(m.fit_sim)),
                   default=-np.inf)  # fmt: skip
        if best <= 0:
            msg = (
                f"{ad.axis}: no model explains the validation data better than its mean "
                f"(best simulation fit {best:.0f} %): nothing usable in this log for {ad.axis}"
            )
            if len(prepared) == 1:
                raise LogError(refusal(f"{path.name}: {msg}", [*warnings, *ad.warnings]))
            warnings += [msg, *ad.warnings]
            continue
        warnings += ad.warnings
        if best < POOR_FIT:
            warnings.append(f"{ad.axis}: the best model reproduces only {best:.0f} % of the "
                            "validation data (simulation fit): treat it as a rough model")  # fmt: skip
        cw = coherence_warning(log, ad.axis, r)
        if cw:
            warnings.append(cw)
        results.append(r)
        figures.append(figs)
        used.append(ad)
    warnings = list(dict.fromkeys(warnings))
    if not results:
        raise LogError(f"{path.name}: nothing usable for identification: " + "; ".join(warnings))
    report = None
    if out is not None:
        from hexagcs.ident.report import write_report

        report = write_report(results, out, {}, figures=figures)
        _insert_section(report, log_section(log, used, warnings))
        for r in results:
            for m in r.models:
                save_model(out / "models" / f"{r.axis or 'data'}_{m.structure}.json", m)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    if getattr(args, "json", False):
        print(jsontext.dumps({
            "log": {"file": path.name, "kind": log.kind, "autopilot": log.provenance.autopilot,
                    "vehicle": log.provenance.vehicle, "version": log.provenance.version,
                    "frame": log.provenance.frame, "board": log.provenance.board},
            "axes": [{"axis": ad.axis, "input": ad.choice.input.label,
                      "output": ad.choice.output.label, "fs": ad.aligned.fs,
                      "estimation": [ad.plan.est.t0, ad.plan.est.t1],
                      "validation": [ad.plan.val.t0, ad.plan.val.t1] if ad.val is not None else None,
                      "parameters": ad.params} for ad in used],
            "warnings": warnings,
            "models": [to_summary_dict(m) for r in results for m in r.models],
        }))  # fmt: skip
    else:
        print(f"{path.name}: {log.provenance.describe()}")
        for ad in used:
            print(f"{ad.axis}: {ad.choice.input.label} → {ad.choice.output.label} at "
                  f"{ad.aligned.fs:.4g} Hz; estimation {ad.plan.est.describe()}")  # fmt: skip
        print_text(results)
        if report is not None:
            print(f"report: {report}")
    return 0
