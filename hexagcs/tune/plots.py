"""PNG figures of a design: root locus of (6.7), pole–zero map, step, Bode, Nyquist.

Rendered with matplotlib's Agg backend, so no display is needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)
import numpy as np  # noqa: E402

from hexagcs.tune.analysis import designed_step  # noqa: E402
from hexagcs.tune.checks import CheckReport, OnboardLoop  # noqa: E402
from hexagcs.tune.dominant_poles import DominantPoleDesign, characteristic  # noqa: E402
from hexagcs.tune.margins import flown_loop_response, frequency_grid, loop_response  # noqa: E402
from hexagcs.tune.plant import trim  # noqa: E402


def _view(design: DominantPoleDesign) -> tuple[float, float, float]:
    """Left, right and half-height of the s-plane window around what matters."""
    left = 2.5 * design.boundary
    right = max(0.5 * design.alpha, 0.0)
    half = max(2.0 * design.beta, 0.5 * abs(left))
    return left, right, half


def plot_root_locus(design: DominantPoleDesign, path: Path) -> Path:
    """Root locus of 1 + KP·G̃(s) = 0 over KP, with s = −mα and the chosen KP marked."""
    p0, p1 = characteristic(design.plant, design.lam, design.pade_order)
    kp_ref = max(abs(design.kp), 1e-6)
    gains = np.concatenate([[0.0], np.geomspace(1e-3 * kp_ref, 1e3 * kp_ref, 800)])
    loci = np.array([np.sort_complex(np.roots(trim(np.polyadd(p0, k * p1)))) for k in gains])
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(loci.real, loci.imag, ".", ms=1.5, color="tab:blue")
    ax.plot(np.roots(trim(p0)).real, np.roots(trim(p0)).imag, "x", color="k", label="KP = 0")
    ax.plot(
        design.poles.real,
        design.poles.imag,
        "o",
        mfc="none",
        color="tab:red",
        ms=8,
        label=f"KP = {design.kp:.4g}",
    )
    ax.plot(
        [design.lam.real] * 2,
        [design.beta, -design.beta],
        "*",
        color="tab:green",
        ms=12,
        label="λ, λ̄",
    )
    ax.axvline(design.boundary, color="tab:orange", ls="--", label=f"s = −mα = {design.boundary:g}")
    _finish_splane(ax, design, "Root locus of (6.7)")
    return _save(fig, path)


def plot_pzmap(design: DominantPoleDesign, path: Path) -> Path:
    """Poles and finite zeros of the closed loop Gc(s)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(design.poles.real, design.poles.imag, "x", color="tab:red", ms=9, label="poles")
    ax.plot(
        design.zeros.real, design.zeros.imag, "o", mfc="none", color="tab:blue", ms=9, label="zeros"
    )
    ax.axvline(design.boundary, color="tab:orange", ls="--", label="s = −mα")
    _finish_splane(ax, design, "Pole–zero map of Gc(s)")
    return _save(fig, path)


def _finish_splane(ax, design: DominantPoleDesign, title: str) -> None:
    left, right, half = _view(design)
    ax.set_xlim(left, right)
    ax.set_ylim(-half, half)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)


def plot_step(design: DominantPoleDesign, report: CheckReport | None, path: Path) -> Path:
    """Designed continuous step, and the step as flown when a report is given."""
    fig, ax = plt.subplots(figsize=(7, 4))
    if report is not None:
        ax.plot(report.t, report.y_designed, label="designed (continuous)")
        ax.plot(report.t, report.y_flown, label="as flown (discrete PID, limits, delay)")
    else:
        t, y = designed_step(design)
        ax.plot(t, y, label="designed (continuous)")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("rate / reference")
    ax.set_title("Step response")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_bode(
    design: DominantPoleDesign, loop: OnboardLoop | None, path: Path, controller=None, plant=None
) -> Path:
    """Bode plot of the loop F·G (exact delay), designed and as flown (by ``controller``,
    against ``plant``: see :func:`hexagcs.tune.checks.flown_loop_response`)."""
    omega = frequency_grid(design)
    curves = [("designed", omega, loop_response(design, omega))]
    if loop is not None:
        curves.append(("as flown",) + flown_loop_response(design, loop, omega, controller, plant))
    fig, (am, ph) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, w, resp in curves:
        am.semilogx(w, 20 * np.log10(np.abs(resp)), label=label)
        ph.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), label=label)
    am.axhline(0, color="0.6", lw=0.8)
    ph.axhline(-180, color="0.6", lw=0.8)
    am.set_ylabel("|L| (dB)")
    ph.set_ylabel("arg L (deg)")
    ph.set_xlabel("ω (rad/s)")
    am.set_title("Loop F(s)G(s)")
    am.legend(loc="best", fontsize=8)
    am.grid(True, which="both", alpha=0.3)
    ph.grid(True, which="both", alpha=0.3)
    return _save(fig, path)


def plot_nyquist(
    design: DominantPoleDesign, loop: OnboardLoop | None, path: Path, controller=None, plant=None
) -> Path:
    """Nyquist curve of F·G for ω > 0 (and its mirror), with −1 marked."""
    omega = frequency_grid(design)
    curves = [("designed", loop_response(design, omega))]
    if loop is not None:
        resp = flown_loop_response(design, loop, omega, controller, plant)[1]
        curves.append(("as flown", resp))
    fig, ax = plt.subplots(figsize=(6, 6))
    for label, resp in curves:
        (line,) = ax.plot(resp.real, resp.imag, label=label)
        ax.plot(resp.real, -resp.imag, ls=":", color=line.get_color())
    ax.plot([-1], [0], "r+", ms=12)
    ax.set_xlim(-4, 2)
    ax.set_ylim(-3, 3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Nyquist")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_all(
    design: DominantPoleDesign,
    report: CheckReport | None,
    loop: OnboardLoop | None,
    outdir: str | Path,
    prefix: str = "tune",
    controller=None,
    plant=None,
) -> list[Path]:
    """Write all five figures to ``outdir`` as ``PREFIX_<kind>.png``; return their paths.

    ``controller`` and ``plant``: the loop as flown, as for :func:`hexagcs.tune.checks.check`.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_root_locus(design, out / f"{prefix}_rlocus.png"),
        plot_pzmap(design, out / f"{prefix}_pzmap.png"),
        plot_step(design, report, out / f"{prefix}_step.png"),
        plot_bode(design, loop, out / f"{prefix}_bode.png", controller, plant),
        plot_nyquist(design, loop, out / f"{prefix}_nyquist.png", controller, plant),
    ]


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
