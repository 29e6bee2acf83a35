"""A campaign's operating points read back: per point and axis its records, throttle,
battery and truth, and the envelope report built from them (``hexagcs envelope``).

A point is what ``[mission.points]`` names (:mod:`hexagcs.campaigns.points`); the
manoeuvres without one are the mission's own point, ``mission``. The throttle of a point
is the mean of the log's ``CTUN.ThO`` (0..1 of the output range; hexa-sitl and ArduCopter
log it) over its estimation window; its battery is the log's ``BAT.Volt`` there, else the
point's ``SIM_BATT_V`` (hexa-sitl's battery); its attitude the tilt of the log's mean
``ATT.Roll`` and ``ATT.Pitch`` there (a wind the position hold leans into, §7.2). The
truth of a point is the simulator's exact model at level hover without wind
(:func:`sitl.model.linearize.hover_model`), whatever the point's wind.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hexagcs.ident.datafiles import read_npz
from hexagcs.ident.envelope import (
    BAND_HZ,
    PlantFigures,
    identify_point,
    relative_change,
    truth_figures,
)
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.preprocess import IdData

#: The name of the mission's own operating point (manoeuvres without ``point``).
MISSION_POINT = "mission"


@dataclass
class PointRecord:
    """One operating point of a campaign, one axis."""

    point: str
    axis: str
    est: IdData
    val: IdData | None
    throttle: float | None
    battery_v: float | None
    params: dict[str, float] = field(default_factory=dict)
    truth: ContinuousModel | None = None
    tilt_deg: float | None = None


def _windows(doc: dict) -> dict[str, tuple[dict, dict]]:
    """Manoeuvre name → (its window, its flight)."""
    return {
        w["manoeuvre"]: (w, f)
        for f in doc.get("flights", [])
        for w in f.get("windows", [])
        if isinstance(w, dict) and "manoeuvre" in w
    }


def _log_means(root: Path, flight: dict, start_us: int, end_us: int) -> dict[str, float]:
    """Mean CTUN.ThO, BAT.Volt and tilt (from ATT.Roll, ATT.Pitch, deg) of a flight's log
    over a window (what the log has)."""
    from hexagcs import logfiles

    name = flight.get("log")
    if not name or not (root / name).exists():
        return {}
    msgs = ("CTUN", "BAT", "ATT")
    try:
        tables = logfiles.load(root / name, msgs).tables(msgs)
    except Exception:  # a broken log: the point then has no throttle, said by the caller
        return {}

    def column(msg: str, fld: str) -> np.ndarray | None:
        tab = tables.get(msg) or {}
        if fld not in tab or "TimeUS" not in tab:
            return None
        t = np.asarray(tab["TimeUS"], dtype=float)
        x = np.asarray(tab[fld], dtype=float)[(t >= start_us) & (t <= end_us)]
        return x if x.size and np.all(np.isfinite(x)) else None

    out = {}
    for key, (msg, fld) in {"throttle": ("CTUN", "ThO"), "battery_v": ("BAT", "Volt")}.items():
        x = column(msg, fld)
        if x is not None:
            out[key] = float(np.mean(x))
    roll, pitch = column("ATT", "Roll"), column("ATT", "Pitch")
    if roll is not None and pitch is not None and roll.size == pitch.size:
        # the mean attitude the point hovered at (the excitation averages out)
        c = np.cos(np.radians(np.mean(roll))) * np.cos(np.radians(np.mean(pitch)))
        out["tilt_deg"] = float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return out


def read_points(directory: str | Path, axes: tuple[str, ...] = ("roll", "pitch")):
    """Every (point, axis) of a campaign with an estimation record, in the mission's order.

    Raises IdentError for a directory that is no campaign, or one with a single point.
    """
    from hexagcs.ident.datafiles import read_manifest_truth

    root = Path(directory)
    path = root / "manifest.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise IdentError(f"{root}: no readable manifest.json ({exc})") from None
    windows = _windows(doc)
    base_truth = read_manifest_truth(path)
    base = doc.get("parameters") or {}
    points_doc = doc.get("points") or {}
    records: list[PointRecord] = []
    found: dict[tuple[str, str], dict[str, str]] = {}
    for d in doc.get("datasets", []):
        name = d.get("manoeuvre")
        if name not in windows or d.get("axis") not in axes:
            continue
        point = windows[name][0].get("point") or MISSION_POINT
        found.setdefault((point, d["axis"]), {}).setdefault(d.get("use", "estimation"), name)
    for (point, axis), uses in found.items():
        if "estimation" not in uses:
            continue
        win, flight = windows[uses["estimation"]]
        sets = root / "datasets"
        est = replace(read_npz(sets / f"{uses['estimation']}.npz", axis), at_trim=True)
        val = None
        if "validation" in uses:
            val = replace(read_npz(sets / f"{uses['validation']}.npz", axis), at_trim=True)
        entry = points_doc.get(point) or {}
        params = {**base, **(entry.get("params") or {})}
        truth = base_truth.get(axis)
        if point != MISSION_POINT:
            t = (entry.get("truth") or {}).get(axis)
            truth = ContinuousModel.from_dict(t, f"{path}: truth of {point}") if t else None
        means = _log_means(root, flight, int(win["start_us"]), int(win["end_us"]))
        volts = means.get("battery_v", params.get("SIM_BATT_V"))
        records.append(PointRecord(point, axis, est, val, means.get("throttle"),
                                   None if volts is None else float(volts),
                                   {k: float(v) for k, v in (entry.get("params") or {}).items()},
                                   truth, means.get("tilt_deg")))  # fmt: skip
    if len({r.point for r in records}) < 2:
        raise IdentError(
            f"{root}: {len({r.point for r in records})} operating point(s) with an estimation "
            "record; the envelope needs two or more ([mission.points], docs/envelope.md)"
        )
    return records, doc


def envelope_report(records: list[PointRecord], band_hz: tuple[float, float] = BAND_HZ) -> dict:
    """Per point and axis the identified figures (and the truth's), and how they move.

    Returns ``{"reference", "points": {point: {throttle, battery_v, params, axes: {axis:
    {identified, truth, fit}}}}, "changes": {axis: {figure: {point: {identified, truth}}}}}``
    with the changes relative to the reference point (the mission's own where flown).
    """
    points: dict[str, dict] = {}
    ident: dict[str, dict[str, PlantFigures]] = {}
    truth: dict[str, dict[str, PlantFigures]] = {}
    for r in records:
        p = points.setdefault(r.point, {"throttle": _round(r.throttle), "battery_v":
                                        _round(r.battery_v), "tilt_deg": _round(r.tilt_deg),
                                        "params": r.params, "axes": {}})  # fmt: skip
        figs, summary = identify_point(r.est, r.val, r.truth, band_hz)
        row = {"identified": figs.to_dict(), "fit": summary}
        ident.setdefault(r.axis, {})[r.point] = figs
        if r.truth is not None:
            tf = truth_figures(r.truth, band_hz)
            truth.setdefault(r.axis, {})[r.point] = tf
            row["truth"] = tf.to_dict()
        p["axes"][r.axis] = row
    ref = MISSION_POINT if MISSION_POINT in points else next(iter(points))
    changes: dict[str, dict] = {}
    for axis, by_point in ident.items():
        if ref not in by_point:
            continue
        out = changes.setdefault(axis, {})
        for fig in ("gain", "hf_gain", "bandwidth_hz", "delay_s"):
            got = relative_change({p: getattr(f, fig) for p, f in by_point.items()}, ref)
            tru = truth.get(axis, {})
            want = (
                relative_change({p: getattr(f, fig) for p, f in tru.items()}, ref)
                if ref in tru
                else {}
            )
            out[fig] = {
                p: {
                    "identified": round(v, 4),
                    **({"truth": round(want[p], 4)} if p in want else {}),
                }
                for p, v in got.items()
            }
    return {"reference": ref, "points": points, "changes": changes}


def _round(x: float | None) -> float | None:
    return None if x is None else round(float(x), 4)
