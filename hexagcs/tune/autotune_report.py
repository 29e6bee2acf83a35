"""autotune's report (``report.md``): per axis the model identified and the one designed on,
the design against the verification flight, and what the robust gate checked and dropped."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hexagcs.tune.advice import doublet_text
from hexagcs.tune.setpoint import weights_line
from sitl.fileio import atomic_write_text


def angle_lines(section: Mapping[str, Any] | None) -> list[str]:
    """The report's table of the angle loops (``autotune.json``'s ``angle`` section)."""
    if not section:
        return []

    def f(x: Any, p: int = 3) -> str:
        if x is None or (isinstance(x, float) and not math.isfinite(x)):
            return "–"
        return f"{x:.{p}g}"

    lines = [
        "",
        "Angle loops (the P of (4.6)/(4.8) around the closed rate loop just designed; the "
        "angle step flown in the angle mode against the same step simulated on the model):",
        "",
        "| axis | parameter | before | designed | bound | PM ° / GM dB | crossover rad/s |"
        " step ° | predicted rise s / overshoot % | flown rise s / overshoot % | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for ax, a in section.items():
        p, v = a.get("predicted") or {}, a.get("verified") or {}
        lines.append(
            f"| {ax} | {a['param']} | {f(a.get('previous'))} | {f(a.get('p'))} | "
            f"{a.get('bound') or '–'} | {f(a.get('pm_deg'))} / {f(a.get('gm_db'))} | "
            f"{f(a.get('crossover_rad_s'))} | {f(a.get('step_deg'))} | {f(p.get('rise_s'))} / "
            f"{f(p.get('overshoot_pct'))} | {f(v.get('rise_s'))} / {f(v.get('overshoot_pct'))} | "
            f"{v.get('verdict') or a.get('refused') or 'not flown'} |"
        )
        notes += [f"- **{ax}** angle (expected): {n}" for n in a.get("notes", [])]
        notes += [f"- **{ax}** angle: {w}" for w in a.get("warnings", [])]
    return lines + [""] + notes


def robust_lines(gate: dict[str, Any] | None) -> list[str]:
    """The report's account of the robust gate: what was checked, what was dropped."""
    if not gate:
        return ["", "Robust check: not run (no drawn vehicles, or not a hexa-sitl vehicle)."]
    c = gate["criteria"]
    lines = [
        "",
        f"Robust check before upload: {gate['samples']} drawn vehicles (seed {gate['seed']}, "
        f"{c['spread']}), wanted {c['min_share'] * 100:g} % passing: stable, peak attitude "
        f"under {c['abort_angle_deg']:g}°, step overshoot at most the design's + "
        f"{c['overshoot_margin_pts']:g} points. "
        + ("The uploaded designs hold." if gate["holds"] else "Nothing that failed went up."),
        "",
    ]

    def lam(v) -> str:
        return "–" if v is None else f"{v[0]:.3g}{v[1]:+.3g}j"

    for i, a in enumerate(gate["attempts"], 1):
        lo, hi = a["failure_rate_ci"]
        designs = ", ".join(
            f"{ax} λ = {lam(d['lam'])} on {d['model']}" for ax, d in a["axes"].items()
        )
        failed = ", ".join(f"{k} {v}" for k, v in a.get("failed", {}).items())
        lines.append(
            f"- attempt {i}: {designs}: {a['pass_share'] * 100:.1f} % passed "
            f"(failure rate {lo * 100:.1f}–{hi * 100:.1f} %, {a['unstable']} unstable)"
            + (f"; failed: {failed}" if failed else "")
            + ("" if a["holds"] else f"; dropped: {', '.join(a.get('dropped', {})) or '–'}")
        )
    for ax, rows in gate.get("screens", {}).items():
        lines += [
            "",
            f"Robust screen of the {ax} fallback designs ({c.get('screen_samples', '?')} "
            "other drawn vehicles each; tried in this order, only those passing all):",
            "",
            "| model | λ | KP | designed overshoot % | passed % | failed |",
            "|---|---|---|---|---|---|",
        ]
        for r in rows:
            failed = ", ".join(f"{k} {v}" for k, v in r["failed"].items()) or "–"
            lines.append(
                f"| {r['model']} | {lam(r['lam'])} | {r['kp']:.3g} | "
                f"{r['designed_overshoot_pct']:.0f} | {r['pass_share'] * 100:.0f} | {failed} |"
            )
    return lines


def design_lines(summary: dict[str, Any]) -> list[str]:
    """Per axis: the model identified, the model designed on (with the reduction's error),
    designed against flown step, and the verdict."""
    lines = []
    for ax, a in summary["axes"].items():
        row = summary.get("ident", {}).get(ax, {})
        red = a.get("reduction") or {}
        err = ""
        if red:
            e = red.get("error_vs_identified", {})
            err = (
                f" ({e.get('max_mag_err_db', math.nan):.2f} dB / "
                f"{e.get('max_phase_err_deg', math.nan):.1f}° from it"
            )
            t = red.get("error_vs_truth")
            if t:
                err += (
                    f", {t['max_mag_err_db']:.2f} dB / {t['max_phase_err_deg']:.1f}° from "
                    "the truth over 0.3–4 Hz"
                )
            err += ")"
        dv = a.get("design_vs_flight") or {}
        v = a.get("verified") or {}
        lines.append(
            f"- **{ax}** identified {a.get('model') or '–'} (best fit "
            f"{row.get('best_fit', '–')}), designed on {a.get('design_model') or '–'}{err}: "
            f"{dv.get('verdict', 'not verified')}; {doublet_text(v.get('doublet_design_fit_pct'))}"
        )
        if a.get("setpoint"):
            lines.append(f"- **{ax}** {weights_line(a['setpoint'])}")
    return lines + ([""] if lines else [])


def verified_noise_lines(filt: dict) -> list[str]:
    """One line per axis: the D-term noise the verification flight measured in hover against
    the joint design's prediction and the current gains' (``filters`` of autotune.json)."""
    design = (filt.get("design") or {}).get("axes", {})
    out = []
    for ax, dn in ((filt.get("verified") or {}).get("dterm_noise") or {}).items():
        flown = dn.get("logged") or dn.get("from_post_filter_gyro")
        if flown is None:
            continue
        d = (design.get(ax) or {}).get("dterm_noise") or {}
        was = d.get("current_measured") or d.get("current")
        text = f"{ax}: D-term noise flown {flown:.2g} in hover"
        if d.get("chosen") is not None:
            text += f" (predicted {d['chosen']:.2g}"
            text += f"; the previous gains' {was:.2g}: {flown / was:.2f}x)" if was else ")"
        out.append(text)
    return out


def write_report(summary: dict[str, Any], out: Path) -> Path:
    """One Markdown page: models, designs, checks and verification side by side."""
    lines = [f"# Autotune report: {summary['mission']}", ""]
    t = summary["timings"]
    lines += [
        f"Campaign {t.get('campaign_s', 0):.1f} s, identification and tuning "
        f"{t.get('ident_tune_s', 0):.1f} s, verification {t.get('verify_s', 0):.1f} s; "
        f"{t.get('wall_s', 0):.1f} s in all.",
        "",
    ]
    lines += [
        "| axis | model | fit sim % | vs truth (dB / °) | λ | KP | KI | KD | PM flown ° |"
        " designed rise s / overshoot % | verified rise s / overshoot % |"
        " doublet: peak / reference, design's fit % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ax, a in summary["axes"].items():
        idr = summary["ident"].get(ax, {})
        tr = idr.get("truth") or {}
        lam = a.get("lam")
        # designed: the step predicted for the verification where there is one (the
        # design as the vehicle's verification flies it), else the design's own
        d, v = a.get("predicted") or a.get("designed", {}), a.get("verified", {})

        def f(x, p=3):
            return (
                "–"
                if x is None or (isinstance(x, float) and not math.isfinite(x))
                else f"{x:.{p}g}"
            )

        lines.append(
            f"| {ax} | {idr.get('structure', '?')} {idr.get('orders', '')} | "
            f"{f(idr.get('fit_sim'))} | {f(tr.get('max_mag_err_db'))} / "
            f"{f(tr.get('max_phase_err_deg'))} | "
            f"{'–' if lam is None else f'{lam[0]:.3g}{lam[1]:+.3g}j'} | {f(a.get('kp'), 4)} | "
            f"{f(a.get('ki'), 4)} | {f(a.get('kd'), 4)} | "
            f"{f(a.get('margins', {}).get('flown_pm_deg'))} | {f(d.get('rise_s'))} / "
            f"{f(d.get('overshoot_pct'))} | {f(v.get('rise_s'))} / {f(v.get('overshoot_pct'))} | "
            f"{f(v.get('doublet_peak_ratio'))}, {f(v.get('doublet_design_fit_pct'))} |"
        )
    lines.append("")
    lines += design_lines(summary)
    lines += [f"- **campaign**: {w}" for w in summary.get("campaign_warnings", [])]
    for ax, row in summary.get("ident", {}).items():
        choice = row.get("choice") or {}
        if choice.get("reason"):
            lines.append(f"- **{ax}** identification chose {choice['reason']}")
        if row.get("unstable"):
            lines.append(f"- **{ax}** {row.get('structure')} model used: {row['unstable']}")
    for ax, a in summary["axes"].items():
        for w in a.get("notes", []):
            lines.append(f"- **{ax}** (expected): {w}")
        for w in a.get("warnings", []):
            lines.append(f"- **{ax}**: {w}")
        v = a.get("verified", {})
        if v.get("warning"):
            lines.append(f"- **{ax}** (verification): {v['warning']}")
        elif v.get("step_flights", 1) > 1:
            lines.append(
                f"- **{ax}** (verification): the rate step was flown {v['step_flights']} times: "
                f"the log dropped records in its rise; measured from `verify/{v['step_dataset']}`"
            )
    for line in verified_noise_lines(summary.get("filters") or {}):
        lines.append(f"- **filters** (verification): {line}")
    lines += angle_lines(summary.get("angle"))
    lines += robust_lines(summary.get("robust"))
    lines += [
        "",
        "Gains: `gains.param` (upload with `hexagcs params upload gains.param`); "
        "models: `models/`; campaign: `campaign/`; verification flights: `verify/`, "
        "`verify-angle/`.",
        "",
    ]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
