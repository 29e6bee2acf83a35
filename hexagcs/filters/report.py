"""``hexagcs filters``' report: one log in, the numbers (a dict for ``--json``), the text
and the PNG figures out.

:func:`analyse` reads the log's gyro batches, its filters (from its parameters) and its
throttle, and computes the hover spectrum, the spectra over the throttle range, the peaks
and what they are, each peak's attenuation by the current filters, the prediction of the
post-filter spectrum (where the log has pre-filter batches) checked against the logged one
(where it has both), and the recommendation. Figures are drawn on bare Agg canvases and
written atomically.
"""

from __future__ import annotations

import io
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hexagcs.filters import analysis, logdata, spectra
from sitl.fileio import atomic_write_bytes

#: Batches within this fraction of the hover throttle make the hover spectrum, those whose
#: rotors stay within it of their hover speed where the log has it (not a take-off's).
HOVER_BAND = 0.2


def hover_throttle(g: logdata.GyroLog, running: np.ndarray) -> tuple[float, str]:
    """The hover throttle: the one the autopilot learned in flight where the log has it
    (ArduCopter's ``MOT_THST_HOVER``), else the median throttle of the batches with the
    motors running."""
    name = g.model.learned_hover_param
    learned = g.params.get(name) if name else None
    if learned and learned > 0:
        return float(learned), name
    if running.size:
        return float(np.median(running)), "median throttle in flight"
    return 0.0, "no throttle logged"


def filter_rate(g: logdata.GyroLog, fs_log: float) -> float:
    """The rate the gyro filters run at: the log's where it logs the gyro at the sensor rate,
    else the one the autopilot's filter model says (ArduPilot's backend rate
    ``INS_GYRO_RATE``; 1 kHz for PX4, whose sensor rate is not in its parameters: said in
    the warnings)."""
    rate = g.model.filter_rate(g.params, g.source, fs_log)
    if note := g.model.filter_rate_note(g.source):
        g.warnings.append(note)
    return rate


def _spectrum_json(s: spectra.Spectrum) -> dict:
    db = 10 * np.log10(np.maximum(s.psd, 1e-20))
    return {"f_hz": np.round(s.f, 3), "resolution_hz": s.resolution_hz, "batches": s.n_batches,
            **{ax: np.round(db[:, i], 2) for i, ax in enumerate(spectra.AXES)}}  # fmt: skip


def _peaks_json(peaks) -> list[dict]:
    return [{"f_hz": p.f_hz, "level_db": p.level_db, "prominence_db": p.prominence_db,
             "kind": p.kind, **{f"{ax}_db": v for ax, v in zip(spectra.AXES, p.axes_db, strict=True)}}
            for p in peaks]  # fmt: skip


def analyse(path: str | os.PathLike, crossover_hz: float = 10.0, axis: str = "roll",
            n_bins: int = 6, model=None) -> tuple[dict, dict]:  # fmt: skip
    """Analyse one log; returns ``(report, work)``: the JSON-ready report and the objects
    the figures (and the joint design, :mod:`hexagcs.filters.joint`) are drawn from.
    ``model``: the vehicle's filter model where it is known (default the one of the log's
    kind). LogError when the log has no gyro data to analyse."""
    return analyse_gyro(logdata.require(logdata.read(path, model)), crossover_hz, axis, n_bins)


def analyse_gyro(g: logdata.GyroLog, crossover_hz: float = 10.0, axis: str = "roll",
                 n_bins: int = 6) -> tuple[dict, dict]:  # fmt: skip
    """:func:`analyse` of gyro batches already read (``g``, with its filter model)."""
    path = g.path
    model = g.model
    fs = float(np.median([b.fs for b in g.batches]))
    current = model.from_params(g.params, filter_rate(g, fs), axis)
    measured_pre = bool(g.pre())
    base = g.pre() or g.post()  # the spectra of what the log shows first: pre-filter
    thr = np.array([g.throttle_of(b) for b in base])
    if g.throttle is not None and not np.any(np.isfinite(thr) & (thr > 0.02)):
        # a throttle logged at other times than the gyro (CTUN off meanwhile) says nothing
        g.throttle = None
        g.warnings.append("the logged throttle (CTUN) does not cover the gyro's samples")
    running = thr[np.isfinite(thr) & (thr > 0.02)]
    hover, hover_src = hover_throttle(g, running)
    if g.throttle is None:
        # no throttle: every batch taken at the hover throttle (where the notch then sits)
        hover = hover or float(model.notch_throttle(g.params) or 0.5)
        thr = np.full(len(base), hover)
        g.warnings.append(f"the notch is placed as at throttle {hover:.2f} throughout")
    if g.throttle is None:
        hover_sel = list(base)
    else:
        hover_sel = [
            b for b, t in zip(base, thr, strict=True) if abs(t - hover) <= HOVER_BAND * hover
        ]
        if len(hover_sel) < 2:  # too few near the learned value: all batches in flight
            hover_sel = [b for b, t in zip(base, thr, strict=True) if t > 0.02] or list(base)
    hover_sel = g.steady_rotors(hover_sel, HOVER_BAND)
    hover_spec = spectra.welch(hover_sel)
    hover_peaks = spectra.find_peaks(hover_spec)
    study = spectra.by_throttle(base, thr, n_bins, np.array([g.rotor_of(b) for b in base]))
    floor = float(np.median(hover_spec.total_db()[hover_spec.f >= spectra.FMIN_HZ]))
    pre = analysis.pre_levels(study, current, measured_pre)
    at_rate = g.source in model.sensor_rate_sources
    if not at_rate:
        g.warnings.append(f"{g.source} is logged slower than the filters run: its peaks may be "
                          "aliases, so the notch is left as it is")  # fmt: skip
    rec = analysis.recommend(study, current, hover, crossover_hz, pre, floor, measured_pre, at_rate)
    report = {
        "log": Path(path).name, "autopilot": g.autopilot, "source": g.source,
        "sample_rate_hz": fs, "filter_rate_hz": current.gyro_rate_hz,
        "resolution_hz": hover_spec.resolution_hz,
        "batches": {"pre_filter": len(g.pre()), "post_filter": len(g.post())},
        "logger_dropped": g.dropped,
        "spectra_of": "pre-filter" if measured_pre else "post-filter",
        "warnings": list(g.warnings) + list(current.notes),
        "hover": {"throttle": hover, "from": hover_src, "batches": len(hover_sel),
                  "peaks": _peaks_json(hover_peaks), "spectrum": _spectrum_json(hover_spec)},
        "throttle": {
            "bins": [{"lo": b.lo, "hi": b.hi, "throttle": b.throttle, "rotor_hz": b.rotor_hz,
                      "fundamental_hz": b.f0_hz, "batches": b.spectrum.n_batches,
                      "peaks": _peaks_json(b.peaks)} for b in study.bins],
            "fundamental_exponent": study.exponent, "fundamental_coefficient": study.f0_at,
            "fundamental_per_rotor_hz": study.rotor_ratio,
            "fixed_resonances_hz": study.fixed,
            "throttle_span_tells_fixed_peaks": study.throttle_span_ok,
            "harmonics": [{"order": h.order, "points": [{"throttle": t, "f_hz": f} for t, f in h.points]}
                          for h in rec["harmonics"]],
        },
        "current": {"params": current.params(), "peaks": pre},
        "recommended": {
            "params": rec["params"], "peaks": rec["peaks"],
            "notch_choice": [{"params": model.notch_params(r["notch"]), "worst_attenuation_db": r["worst_attenuation_db"],
                              "phase_lag_deg": r["phase_lag_deg"]} for r in rec["notch_choice"]],
        },
        "crossover_hz": crossover_hz, "axis": axis,
        "phase_lag_deg": rec["phase_lag_deg"],
    }  # fmt: skip
    work = {"g": g, "current": current, "recommended": rec["filters"], "hover_spec": hover_spec,
            "hover_peaks": hover_peaks, "hover_batches": hover_sel, "study": study, "base": base,
            "throttles": thr, "hover": hover, "pre": pre, "floor_db": floor,
            "measured_pre": measured_pre, "design_notch": at_rate}  # fmt: skip
    report["prediction"] = _prediction(g, current, rec["filters"], hover_sel, hover, work)
    return report, work


def _prediction(g, current, recommended, hover_sel, hover, work) -> dict | None:
    """Predicted post-filter hover spectra (current and recommended filters) from the
    pre-filter batches; checked against the logged post-filter ones where both exist."""
    if not g.pre():
        return {"available": False, "why": g.model.no_pre_filter()}
    out: dict = {"available": True}
    for name, fset in (("current", current), ("recommended", recommended)):
        spec = spectra.welch(analysis.refilter(g, fset, hover_sel))
        work[f"predicted_{name}"] = spec
        out[name] = {"peaks": [{"f_hz": p.f_hz, "pre_db": p.level_db, "post_db": spec.level_db(p.f_hz)}
                               for p in work["hover_peaks"]]}  # fmt: skip
    post = g.post()
    if post:
        thr = np.array([g.throttle_of(b) for b in post])
        sel = g.steady_rotors(
            [b for b, t in zip(post, thr, strict=True) if abs(t - hover) <= HOVER_BAND * hover]
            or post,
            HOVER_BAND,
        )
        # the same throttle range on both sides: the pre batches nearest each post batch
        measured = spectra.welch(sel)
        work["measured_post"] = measured
        # checked as logged: at the resolution the post-filter samples were written at
        predicted = work["predicted_current"]
        if any(b.lsb > 0 for b in sel):
            lsb = max(b.lsb for b in sel)
            batches = analysis.refilter(g, current, hover_sel)
            predicted = spectra.welch(analysis.as_logged([replace(b, lsb=lsb) for b in batches]))
        checks = analysis.compare_at_peaks(predicted, measured,
                                           [p.f_hz for p in work["hover_peaks"]])  # fmt: skip
        out["check"] = [{"f_hz": c.f_hz, "predicted_db": c.predicted_db, "measured_db": c.measured_db,
                         "difference_db": c.difference_db} for c in checks]  # fmt: skip
    return out


def text(report: dict) -> str:
    """The report as lines for a terminal."""
    r = report
    lines = [f"{r['log']}: {r['autopilot']}, {r['source']}, {r['sample_rate_hz']:.0f} Hz, "
             f"{r['batches']['pre_filter']} pre-filter / {r['batches']['post_filter']} post-filter batches; "
             f"Welch resolution {r['resolution_hz']:.2f} Hz; spectra of the {r['spectra_of']} gyro"]  # fmt: skip
    lines += [f"warning: {w}" for w in r["warnings"]]
    h = r["hover"]
    lines.append(f"hover (throttle {h['throttle']:.3f} from {h['from']}, {h['batches']} batches): peaks "
                 + ", ".join(f"{p['f_hz']:.1f} Hz {p['level_db']:.1f} dB" for p in h["peaks"]))  # fmt: skip
    t = r["throttle"]
    for b in t["bins"]:
        f0 = "-" if b["fundamental_hz"] is None else f"{b['fundamental_hz']:.1f} Hz"
        lines.append(f"  throttle {b['lo']:.2f}-{b['hi']:.2f}: fundamental {f0}; "
                     + ", ".join(f"{p['f_hz']:.0f} Hz {p['kind']}" for p in b["peaks"]))  # fmt: skip
    if t["fundamental_exponent"] is not None:
        lines.append(f"the fundamental goes as throttle^{t['fundamental_exponent']:.2f} "
                     "(a throttle notch assumes ^0.50)")  # fmt: skip
    if not t["throttle_span_tells_fixed_peaks"]:
        lines.append("the throttle range flown is too narrow to tell fixed resonances from motor "
                     "peaks: fly climbs and descents (or a throttle sweep) for that")  # fmt: skip
    if t["fixed_resonances_hz"]:
        lines.append(
            "fixed resonances: " + ", ".join(f"{f:.1f} Hz" for f in t["fixed_resonances_hz"])
        )
    lines.append(
        "each peak against the gyro filters (their power gain averaged over the bin's batches, the notch where each batch's throttle put it):"
    )
    for p in r["recommended"]["peaks"]:
        est = " (estimated)" if p["pre_is_estimate"] else ""
        lines.append(f"  {p['f_hz']:6.1f} Hz at throttle {p['throttle']:.2f} ({p['kind']}): pre-filter "
                     f"{p['pre_db']:.1f} dB{est}; current {p['current_gain_db']:.1f} dB, "
                     f"recommended {p['recommended_gain_db']:.1f} dB")  # fmt: skip
    pred = r["prediction"]
    if pred and pred.get("check"):
        lines.append("predicted against logged post-filter spectrum at each peak:")
        lines += [f"  {c['f_hz']:6.1f} Hz: predicted {c['predicted_db']:.1f} dB, logged "
                  f"{c['measured_db']:.1f} dB ({c['difference_db']:+.1f} dB)" for c in pred["check"]]  # fmt: skip
    elif pred and not pred.get("available"):
        lines.append(f"no prediction: {pred['why']}")
    lines.append(
        "recommended: " + " ".join(f"{k}={_num(v)}" for k, v in r["recommended"]["params"].items())
    )
    for name in ("current", "recommended"):
        lag = r["phase_lag_deg"][name]
        lines.append(f"phase lag at {r['crossover_hz']:g} Hz ({name}): {lag['feedback']['total']:.1f} deg "
                     f"on P and I, {lag['d']['total']:.1f} deg on D")  # fmt: skip
    return "\n".join(lines)


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _png(fig: Figure, path: Path) -> str:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write_bytes(path, buf.getvalue())
    return path.name


def plots(report: dict, work: dict, outdir: Path) -> list[str]:
    """spectrum.png (hover spectrum per axis, peaks marked, predictions where made) and
    spectrogram.png (spectrum against throttle, fitted harmonics, the current notch)."""
    outdir.mkdir(parents=True, exist_ok=True)
    names = [_plot_spectrum(report, work, outdir / "spectrum.png"),
             _plot_spectrogram(report, work, outdir / "spectrogram.png")]  # fmt: skip
    return names


def _plot_spectrum(report, work, path) -> str:
    s = work["hover_spec"]
    fig = Figure(figsize=(9, 5))
    ax = fig.add_subplot(111)
    db = 10 * np.log10(np.maximum(s.psd, 1e-20))
    for i, name in enumerate(spectra.AXES):
        ax.plot(s.f, db[:, i], lw=0.8, label=f"{name} ({report['spectra_of']})")
    for key, style in (("predicted_current", "k--"), ("predicted_recommended", "g--"),
                       ("measured_post", "r:")):  # fmt: skip
        if key in work:
            ax.plot(
                work[key].f,
                work[key].total_db(),
                style,
                lw=1,
                label=key.replace("_", " ") + " (sum)",
            )
    for p in work["hover_peaks"]:
        ax.axvline(p.f_hz, color="0.5", lw=0.6, ls=":")
        ax.annotate(f"{p.f_hz:.0f} Hz", (p.f_hz, p.level_db), fontsize=7, rotation=90, va="bottom")
    ax.set_xlim(0, s.fs / 2)
    ax.set_xlabel(f"frequency (Hz), resolution {s.resolution_hz:.2f} Hz")
    ax.set_ylabel("PSD (dB re (rad/s)^2/Hz)")
    ax.set_title(f"{report['log']}: gyro at hover (throttle {report['hover']['throttle']:.2f})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _png(fig, path)


def _plot_spectrogram(report, work, path) -> str:
    base, thr = work["base"], work["throttles"]
    order = [i for i in np.argsort(thr) if np.isfinite(thr[i]) and thr[i] > 0.02] or list(
        range(len(base))
    )
    nper = min(min(len(base[i].xyz) for i in order), 1024)
    rows = [spectra.welch([base[i]], nper) for i in order]
    f = rows[0].f
    img = np.array([r.total_db() for r in rows])
    fig = Figure(figsize=(9, 5))
    ax = fig.add_subplot(111)
    y = np.arange(len(order) + 1)
    mesh = ax.pcolormesh(
        f, y, img[:, :-1] if img.shape[1] == f.size else img, shading="auto", cmap="viridis"
    )
    fig.colorbar(mesh, ax=ax, label="PSD, three axes summed (dB)")
    t_sorted = thr[order]
    study = work["study"]
    for n in (1, 2, 3):
        fit = [study.f0_of(t) for t in t_sorted]
        if all(v is not None for v in fit):
            ax.plot(np.array(fit) * n, y[:-1] + 0.5, "w--", lw=0.8)
    for notch in work["current"].notches:
        c = notch.fundamental(t_sorted)
        for n in [i + 1 for i in range(8) if notch.harmonics >> i & 1]:
            ax.plot(c * n, y[:-1] + 0.5, "r-", lw=0.8)
    ticks = np.linspace(0, len(order) - 1, min(6, len(order))).astype(int)
    ax.set_yticks(ticks + 0.5, [f"{t_sorted[i]:.2f}" for i in ticks])
    ax.set_xlim(0, min(f[-1], 500.0))
    ax.set_ylabel("throttle (batches sorted by it)")
    ax.set_xlabel("frequency (Hz)")
    ax.set_title("gyro spectrum against throttle; white: fitted harmonics, red: current notch")
    return _png(fig, path)
