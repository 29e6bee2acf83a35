"""Identification report: a Markdown page with PNG figures per axis.

Figures follow the thesis's chapter 5: PSDs of input and output before and after the
low-pass (Fig. 5.7), input–output coherence (5.1) (Fig. 5.5), simulated output against the
validation data (Fig. 5.12), residual tests with their bounds (Fig. 5.13, Appendix B), Bode
plots of the models against the H1 estimate and the truth, step responses, and the
pole–zero map. Bode and step figures shade each model's ±1 standard deviation, the
parameter covariance carried through d2c (:mod:`hexagcs.ident.uncertainty`; MATLAB's
``showConfidence`` draws the same one-SD region by default).
Figures are drawn on bare Agg canvases, so nothing changes pyplot's global backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.pipeline import IdentResult
from hexagcs.ident.spectra import coherence, psd
from hexagcs.ident.truth import truth_response
from hexagcs.ident.validate import INITIAL_TEXT, compare
from sitl.fileio import atomic_write_text

DPI = 90
#: Margins around the axes in inches (left, bottom, right, top), room for the tick labels,
#: axis labels and a title. Fixed rather than fitted with ``tight_layout``, which lays
#: every figure out by drawing it once more: half of the report's plotting time.
MARGINS_IN = (0.85, 0.55, 0.2, 0.4)


def _finish(
    fig: Figure, path: Path, grid: Sequence, legend: Sequence, fontsize: int = 8,
    hspace: float = 0.2, wspace: float = 0.2,
) -> str:  # fmt: skip
    """Grid, legends and margins, write the PNG; returns its file name.

    ``hspace`` and ``wspace`` are the gaps between subplots as fractions of their height
    and width, as in ``Figure.subplots_adjust``.
    """
    for ax in grid:
        ax.grid(alpha=0.3, which="both")
    for ax in legend:
        ax.legend(fontsize=fontsize)
    w, h = fig.get_size_inches()
    left, bottom, right, top = MARGINS_IN
    fig.subplots_adjust(left=left / w, bottom=bottom / h, right=1 - right / w, top=1 - top / h,
                        hspace=hspace, wspace=wspace)  # fmt: skip
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path.name


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 10 * np.log10(np.maximum(x, 1e-300))


def _tag(r: IdentResult) -> str:
    return r.axis or "data"


def plot_psd(r: IdentResult, out: Path) -> str:
    fig = Figure(figsize=(8, 3.2))
    axes = fig.subplots(1, 2)
    for ax, key, label in zip(axes, ("u", "y"), ("input u", "output y"), strict=True):
        f, p = psd(getattr(r.raw_est, key), r.est.fs)
        ax.plot(f, _db(p), "-", lw=1, label="raw")
        f, p = psd(getattr(r.est, key), r.est.fs)
        ax.plot(f, _db(p), ":", lw=1.5, label="filtered" if r.cutoff_hz else "prepared")
        ax.set(xlabel="Frequency [Hz]", ylabel="Power [dB/Hz]", title=label)
    return _finish(fig, out / f"psd_{_tag(r)}.png", axes, axes, wspace=0.3)


def plot_coherence(r: IdentResult, out: Path) -> str:
    fig = Figure(figsize=(8, 3))
    ax = fig.subplots()
    f, c = coherence(r.est.u, r.est.y, r.est.fs)
    ax.plot(f, c, lw=1, label="estimation data")
    ax.axhline(r.freq.threshold, color="k", ls="--", lw=0.8, label=f"{r.freq.threshold:g}")
    ax.axvspan(*r.band_hz, color="C2", alpha=0.08, label="band")
    ax.set(xlabel="Frequency [Hz]", ylabel="Squared coherence", ylim=(0, 1.05))
    return _finish(fig, out / f"coherence_{_tag(r)}.png", [ax], [ax], 8)


def plot_compare(r: IdentResult, out: Path) -> str:
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    t = r.val.t - r.val.t[0]
    ax.plot(t, r.val.y, "k", lw=1.2, label="measured")
    span = float(np.max(np.abs(r.val.y))) or 1.0
    for i, m in enumerate(r.models):
        with np.errstate(over="ignore", invalid="ignore"):
            # the output the fit was computed from
            yhat = compare(m, r.val.u, r.val.y, offsets=m.fit_initial == "state+offsets")[1]
        bad = ~np.isfinite(yhat) | (np.abs(yhat) > 10 * span)
        if bad.any():
            # an unstable model's simulation diverges: draw it until it leaves the picture so
            # the measured output stays readable
            yhat = np.where(np.cumsum(bad) > 0, np.nan, yhat)
            label = f"{m.name}: diverges"
        else:
            label = f"{m.name}: {m.fit_sim:.1f} %"
        ax.plot(t, yhat, color=f"C{i}", lw=0.9, label=label)
    ax.set(xlabel="Time [s]", ylabel="Output", title="Simulated output, validation data")
    return _finish(fig, out / f"compare_{_tag(r)}.png", [ax], [ax], 8)


def plot_residuals(r: IdentResult, out: Path) -> str:
    fig = Figure(figsize=(8, 5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, m in enumerate(r.models):
        ra = r.residuals[m.name]
        ax1.plot(ra.lags, ra.r_ee, ".-", color=f"C{i}", lw=0.8, label=m.name)
        ax2.plot(ra.lags, ra.r_eu_norm, ".-", color=f"C{i}", lw=0.8)
        ax2.axhline(ra.r_eu_norm_bound, color=f"C{i}", ls=":", lw=0.8)
        ax2.axhline(-ra.r_eu_norm_bound, color=f"C{i}", ls=":", lw=0.8)
    ra = r.residuals[r.models[0].name]
    for s in (1, -1):
        ax1.axhline(s * ra.r_ee_bound, color="k", ls="--", lw=0.8)
    ax1.set(ylabel="R_εε(τ)/R_εε(0)", title="Auto-correlation of residuals (B.4), 99 % bound")
    ax2.set(xlabel="Lag [samples]", ylabel="normalised R_εu(τ)",
            title="Input–residual cross-correlation (B.2), ±3√Pr (B.3)")  # fmt: skip
    return _finish(fig, out / f"residuals_{_tag(r)}.png", (ax1, ax2), [ax1], hspace=0.35)


def _model_response(m: Model, w: np.ndarray) -> np.ndarray:
    cont: ContinuousModel | None = m.continuous
    return cont.freqresp(w) if cont is not None else m.freqresp(w)


def _phase_deg(
    h: np.ndarray, f: np.ndarray, f_ref: float, near: float | None = None
) -> np.ndarray:  # fmt: skip
    """Unwrapped phase in degrees on the branch that is within ±180° at ``f_ref`` or, with
    ``near``, on the branch whose value at ``f_ref`` is nearest ``near``.

    Every curve of a plot then shares one branch: unwrapped from its own first sample, the
    truth of a roll axis came out 360° above models that agree with it.
    """
    phase = np.degrees(np.unwrap(np.angle(h)))
    ref = phase[np.argmin(np.abs(f - f_ref))]
    return phase - 360.0 * np.round((ref - (near or 0.0)) / 360.0)


def _bands(m: Model, w: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """±1 SD of a model's magnitude (dB) and phase (°), or None without a covariance."""
    from hexagcs.ident.errors import IdentError
    from hexagcs.ident.uncertainty import frequency_band

    try:
        sd_db, sd_deg = frequency_band(m, w)
    except (ValueError, IdentError, np.linalg.LinAlgError, FloatingPointError):
        return None
    return (sd_db, sd_deg) if np.all(np.isfinite(sd_db)) else None


def _nonparametric(r: IdentResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """The non-parametric response to draw: P_ry/P_ru with the excitation, else H1."""
    from hexagcs.ident.closedloop import excitation_response

    if r.est.r is not None:
        e = excitation_response(r.est.u, r.est.y, r.est.r, r.est.fs)
        return e.f, e.H, e.coherence, "P_ry/P_ru"
    fr = r.freq
    sel = fr.f > 0
    return fr.f[sel], fr.H[sel], fr.coherence[sel], "H1"


def _stretches(f: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) frequency of each run of True in ``mask``, runs of one bin dropped."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == mask.size - 1):
            end = i if m else i - 1
            if end > start:
                out.append((float(f[start]), float(f[end])))
            start = None
    return out


def plot_bode(r: IdentResult, out: Path, truth: object | None = None) -> str:
    """Truth, every model with its ±1 SD band, the non-parametric estimate and the excited band."""
    fig = Figure(figsize=(8, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    nyq = 0.5 * r.est.fs
    f = np.geomspace(max(r.band_hz[0] / 3, 1e-3), 0.95 * nyq, 300)
    w = 2 * np.pi * f
    # the curves first: the H1 points are then drawn on the branch of the best model
    curves = []
    if truth is not None:
        curves.append((truth_response(truth, f)[0], dict(color="k", lw=2), "truth"))
    for i, m in enumerate(r.models):
        curves.append((_model_response(m, w), dict(color=f"C{i}", lw=1), m.name))
    # one branch for all: each curve's phase nearest the first curve's in mid-band, where
    # the responses agree best (at the band's low end the phase of a roll axis sits near
    # ±180°, and a branch chosen there flips between curves that agree)
    f_mid = float(np.sqrt(r.band_hz[0] * r.band_hz[1]))
    near = float(_phase_deg(curves[0][0], f, f_mid)[np.argmin(np.abs(f - f_mid))])
    phases = [_phase_deg(h, f, f_mid, near) for h, _, _ in curves]
    for (h, style, label), ph in zip(curves, phases, strict=True):
        ax1.semilogx(f, 20 * np.log10(np.abs(h)), label=label, **style)
        ax2.semilogx(f, ph, **style)
    for i, m in enumerate(r.models):
        band = _bands(m, w)
        if band is None:
            continue
        h = _model_response(m, w)
        mag, ph = 20 * np.log10(np.abs(h)), _phase_deg(h, f, f_mid, near)
        ax1.fill_between(f, mag - band[0], mag + band[0], color=f"C{i}", alpha=0.15, lw=0)
        ax2.fill_between(f, ph - band[1], ph + band[1], color=f"C{i}", alpha=0.15, lw=0)
    ref = _phase_deg(_model_response(r.best, w), f, f_mid, near)
    fh_all, h_all, coh, what = _nonparametric(r)
    good = coh >= r.freq.threshold
    for mask, style, label in ((good, "o", f"{what}, coherence ≥ {r.freq.threshold:g}"),
                               (~good, "x", f"{what}, coherence < {r.freq.threshold:g}")):  # fmt: skip
        if mask.any():
            fh = fh_all[mask]
            ph = np.degrees(np.angle(h_all[mask]))
            # each point on the 360° branch nearest the best model (noise makes the points
            # themselves unsafe to unwrap)
            ph += 360.0 * np.round((np.interp(np.log(fh), np.log(f), ref) - ph) / 360.0)
            ax1.semilogx(fh, 20 * np.log10(np.abs(h_all[mask])), style, ms=3,
                         color="0.5", alpha=0.6, label=label)  # fmt: skip
            ax2.semilogx(fh, ph, style, ms=3, color="0.5", alpha=0.6)
    # the band the experiment excited: where the coherence holds, in contiguous stretches
    for i, (lo, hi) in enumerate(_stretches(fh_all, good)):
        for ax in (ax1, ax2):
            ax.axvspan(lo, hi, color="C2", alpha=0.08, lw=0,
                       label="excited (coherence)" if i == 0 and ax is ax1 else None)  # fmt: skip
    ax1.set(ylabel="Magnitude [dB]",
            title="Frequency response (shaded: ±1 SD of each model; green: the excited band)")  # fmt: skip
    ax2.set(xlabel="Frequency [Hz]", ylabel="Phase [deg]")
    return _finish(fig, out / f"bode_{_tag(r)}.png", (ax1, ax2), [ax1], 7, hspace=0.08)


def plot_step(r: IdentResult, out: Path) -> str:
    """Unit-step responses of the continuous models with their ±1 SD bands."""
    from hexagcs.ident.errors import IdentError
    from hexagcs.ident.uncertainty import step_band, step_response

    fig = Figure(figsize=(8, 3.8))
    ax = fig.subplots()
    horizon = 3.0 / max(r.band_hz[0], 0.1)  # a few periods of the lowest excited frequency
    t = np.linspace(0.0, min(horizon, 3.0), 301)
    for i, m in enumerate(r.models):
        if m.continuous is None:
            continue
        try:
            y, sd = step_band(m, t)
        except (ValueError, IdentError, np.linalg.LinAlgError):
            y, sd = step_response(m.continuous, t), None
        ax.plot(t, y, color=f"C{i}", lw=1, label=m.name)
        if sd is not None and np.all(np.isfinite(sd)):
            ax.fill_between(t, y - sd, y + sd, color=f"C{i}", alpha=0.15, lw=0)
    ax.set(xlabel="Time [s]", ylabel="Output per unit input",
           title="Step response of the continuous models (shaded: ±1 SD)")  # fmt: skip
    return _finish(fig, out / f"step_{_tag(r)}.png", (ax,), [ax])


def plot_pz(r: IdentResult, out: Path) -> str:
    fig = Figure(figsize=(4.8, 4.8))
    ax = fig.subplots()
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.6)
    for i, m in enumerate(r.models):
        p, z = m.poles(), m.zeros()
        ax.plot(p.real, p.imag, "x", color=f"C{i}", ms=7, label=m.name)
        ax.plot(z.real, z.imag, "o", mfc="none", color=f"C{i}", ms=6)
    ax.set(xlabel="Re z", ylabel="Im z", title="Poles (x) and zeros (o)", aspect="equal")
    return _finish(fig, out / f"pz_{_tag(r)}.png", [ax], [ax], 7)


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "–" if x is None or not np.isfinite(x) else format(x, spec)


def _poly(coefs: np.ndarray, var: str) -> str:
    n = len(coefs) - 1
    terms = []
    for i, c in enumerate(coefs):
        p = n - i
        terms.append(f"{c:.4g}" + (f"·{var}^{p}" if p > 1 else f"·{var}" if p == 1 else ""))
    return " + ".join(terms).replace("+ -", "− ")


def _axis_markdown(r: IdentResult, figs: dict[str, str], truth: object | None) -> list[str]:
    name = r.axis or "data"
    k = r.models[0].k_pred
    lines = [
        f"## {name}",
        "",
        f"Estimation {r.est.N} samples, validation {r.val.N} samples, Ts = {r.est.Ts:.6g} s; "
        f"band {r.band_hz[0]:g}–{r.band_hz[1]:g} Hz; "
        + (f"zero-phase low-pass at {r.cutoff_hz:g} Hz." if r.cutoff_hz else "no low-pass."),
        "",
        f"| model | fit est % | fit sim % | fit pred({k}) % | loss | λ | white | independent |"
        + (" max mag err dB | max phase err ° |" if r.truth else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|---|" if r.truth else ""),
    ]
    for m in r.models:
        ra = r.residuals[m.name]
        row = (f"| {m.name}{' (best)' if m is r.best else ''}"
               f"{' (unstable, fits over windows)' if m.diverges else ''} | {_fmt(m.fit_est)} | "
               f"{_fmt(m.fit_sim)} | {_fmt(m.fit_pred)} | {m.loss:.3g} | {m.noise_variance:.3g} | "
               f"{'yes' if ra.white else 'no'} | {'yes' if ra.independent else 'no'} |")  # fmt: skip
        if r.truth:
            tc = r.truth[m.name]
            row += f" {tc.mag_max_db:.2f} | {tc.phase_max_deg:.1f} |"
        lines.append(row)
    how = sorted({INITIAL_TEXT[m.fit_initial] for m in r.models if m.fit_initial})
    if how:
        lines += ["", f"Fits: {'; '.join(how)}."]
    if r.choice:
        lines += ["", f"Chosen: {r.choice['reason']}."]
    for mname, note in r.unstable_notes.items():
        lines += ["", f"{mname}: {note}."]
    b = r.best
    lines += ["", f"Best model {b.name}; parameters (± one standard deviation):", ""]
    lines += [
        f"- {n} = {v:.6g} ± {s:.2g}" for n, v, s in zip(b.param_names, b.params, b.std, strict=True)
    ]
    if b.continuous is not None:
        c = b.continuous
        lines += ["", f"G(s) = ({_poly(c.num, 's')}) / ({_poly(c.den, 's')})"
                  + (f" · exp(−{c.delay:.4g}·s)" if c.delay else "")]  # fmt: skip
    lines.append("")
    for key, title in (("psd", "Spectra"), ("coherence", "Coherence"), ("compare", "Validation"),
                       ("residuals", "Residuals"), ("bode", "Bode"), ("step", "Step"),
                       ("pz", "Poles and zeros")):  # fmt: skip
        lines += [f"![{title} {name}]({figs[key]})", ""]
    return lines


#: The figures of one axis, in the report's order.
FIGURE_KINDS = ("psd", "coherence", "compare", "residuals", "bode", "step", "pz")


def draw_figure(kind: str, r: IdentResult, out: Path, truth: object | None = None) -> str:
    """Draw one figure of one axis (a kind of ``FIGURE_KINDS``); returns its file name."""
    if kind == "bode":
        return plot_bode(r, out, truth)
    plot = {"psd": plot_psd, "coherence": plot_coherence, "compare": plot_compare,
            "residuals": plot_residuals, "step": plot_step, "pz": plot_pz}[kind]  # fmt: skip
    return plot(r, out)


def axis_figures(r: IdentResult, out: Path, truth: object | None = None) -> dict[str, str]:
    """Draw the figures of one axis into ``out``; returns their file names by kind."""
    return {kind: draw_figure(kind, r, out, truth) for kind in FIGURE_KINDS}


def write_report(
    results: Sequence[IdentResult],
    out_dir: str | Path,
    truths: dict[str | None, object] | None = None,
    figures: Sequence[dict[str, str] | None] | None = None,
) -> Path:
    """Write ``report.md`` and its PNG figures for each axis into ``out_dir``.

    Parameters
    ----------
    results
        One ``IdentResult`` per axis.
    truths
        Optional true plant per axis name, drawn in the Bode plots.
    figures
        Figures already drawn into ``out_dir`` (``axis_figures``, e.g. by the workers of
        ``batch.identify_axes``), one entry per result; None entries are drawn here.

    Returns
    -------
    Path
        The Markdown file.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    truths = truths or {}
    lines = ["# Identification report", ""]
    for i, r in enumerate(results):
        truth = truths.get(r.axis)
        figs = figures[i] if figures is not None else None
        if figs is None:
            figs = axis_figures(r, out, truth)
        lines += _axis_markdown(r, figs, truth)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
