"""The robust check's files: rows, summary, histograms and a Markdown report.

Written into ``--out DIR``: ``draws.jsonl`` (one metrics row per draw), ``robust.json`` (the
summary), ``hist_*.png`` and ``report.md``. Each file is written atomically.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs import jsontext
from sitl.fileio import atomic_write_bytes, atomic_write_text

HISTOGRAMS = (
    ("overshoot_pct", "step overshoot (%)"),
    ("rise_s", "step rise time (s)"),
    ("peak_angle_deg", "peak attitude (°)"),
)


def _histogram(rows, key_of, title, marks) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    fig.subplots_adjust(left=0.1, right=0.97, top=0.9, bottom=0.15)
    for label, key in key_of:
        vals = np.array([r[key] for r in rows if r.get(key) is not None], dtype=float)
        if vals.size:
            ax.hist(vals, bins=40, alpha=0.55, label=label)
    for x, label in marks:
        ax.axvline(x, color="k", ls="--", lw=1)
        ax.text(x, ax.get_ylim()[1] * 0.95, f" {label}", fontsize=8, va="top")
    ax.set_title(title)
    ax.set_ylabel("draws")
    if len(key_of) > 1:
        ax.legend(fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "–" if v is None else format(v, spec)


def markdown(summary: Mapping[str, Any], figures: Sequence[str]) -> str:
    c = summary["criteria"]
    lo, hi = summary["failure_rate_ci"]
    verdict = "hold" if summary["holds"] else "do NOT hold"
    lines = [
        f"# Robust check of {summary['source']}",
        "",
        f"The gains **{verdict}**: {summary['pass_share'] * 100:.2f} % of "
        f"{summary['flyable']} flyable draws passed (wanted {c['min_share'] * 100:g} %). "
        f"Failure rate {summary['failure_rate'] * 100:.2f} % "
        f"({summary['confidence'] * 100:.0f} % interval {lo * 100:.2f}–{hi * 100:.2f} %); "
        f"{summary['unstable']} unstable.",
        "",
        f"Seed {summary['seed']}, spread `{summary['vary']}`.",
        "",
        "A draw passes when it flew stable, its peak attitude stayed under "
        f"{c['abort_angle_deg']:g}° and each rate step overshot at most the reference + "
        f"{c['overshoot_margin_pts']:g} points. References: "
        + ", ".join(
            f"{ax} {v:.1f} % ({c['reference_from'][ax]})"
            for ax, v in c["reference_overshoot_pct"].items()
        )
        + ".",
        "",
        "## Percentiles",
        "",
        "| metric | p1 | p5 | p50 | p95 | p99 |",
        "|---|---|---|---|---|---|",
    ]
    for key, q in summary["percentiles"].items():
        lines.append(
            f"| {key} | " + " | ".join(_fmt(q[f"p{p}"]) for p in (1, 5, 50, 95, 99)) + " |"
        )
    lines += ["", "## Worst draws", "", "| draw | why | re-fly |", "|---|---|---|"]
    for w in summary["worst"]:
        why = "; ".join(w["why"]) or "passes"
        lines.append(f"| {w['draw']} | {why} | `{w['refly']}` |")
    if summary["not_flyable"]:
        lines += ["", f"{len(summary['not_flyable'])} draws could not fly (not counted):"]
        lines += [f"- {d['draw']}: {d['reason']}" for d in summary["not_flyable"][:10]]
    lines += [""] + [f"![{f}]({f})" for f in figures] + [""]
    return "\n".join(lines)


def write(out: Path, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> Path:
    """Write every file of the check into ``out``; returns the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "draws.jsonl", "".join(jsontext.dumps(r) + "\n" for r in rows))
    atomic_write_text(out / "robust.json", jsontext.dumps(summary, indent=1) + "\n")
    flyable = [r for r in rows if r.get("feasible")]
    ref = summary["criteria"]["reference_overshoot_pct"]
    margin = summary["criteria"]["overshoot_margin_pts"]
    figures = []
    for key, title in HISTOGRAMS:
        if key == "peak_angle_deg":
            key_of = [("all axes", key)]
            marks = [(summary["criteria"]["abort_angle_deg"], "abort bound")]
        else:
            key_of = [(ax, f"{ax}_{key}") for ax in summary["axes"]]
            marks = (
                [(v + margin, f"{ax} bound") for ax, v in ref.items()]
                if key == "overshoot_pct"
                else []
            )
        name = f"hist_{key}.png"
        atomic_write_bytes(out / name, _histogram(flyable, key_of, title, marks))
        figures.append(name)
    path = out / "report.md"
    atomic_write_text(path, markdown(summary, figures))
    return path
