"""Reading identification data: CSV, NPZ and campaign directories.

* ``.csv``: a header row naming the columns, at least ``t``, ``u`` and ``y`` (any order,
  other columns ignored), then one sample per row; ``#`` lines are comments.
* ``.npz``: arrays ``t``, ``u`` and ``y``.
* a campaign directory: ``datasets/<axis>_est.npz`` and optionally
  ``datasets/<axis>_val.npz`` for axis in roll, pitch, yaw, each with ``t``, ``u``, ``y``,
  and a ``manifest.json`` next to ``datasets/``. From the manifest only an optional
  ``"truth"`` object is read: ``{"roll": {"num": [...], "den": [...], "delay": 0.0}, ...}``
  (continuous, descending powers of s, delay in seconds).

A column ``exc`` (a campaign dataset's known excitation) becomes ``IdData.r``, the
instrument of the closed-loop methods (:mod:`hexagcs.ident.closedloop`); from a campaign
of hexa-sitl the manifest's ``parameters`` also give the onboard controller each record
was flown with (``IdData.loop``), for the indirect approach.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs.errors import FileFormatError
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.preprocess import IdData

AXES = ("roll", "pitch", "yaw")
#: A record whose controller output sat at its limit longer than this share gets no known
#: loop: the indirect approach takes the controller out as the linear loop it is not then.
MAX_SATURATED_FOR_LOOP = 0.01
REQUIRED = ("t", "u", "y")


def _from_columns(cols: dict[str, np.ndarray], path: Path, axis: str | None) -> IdData:
    missing = [k for k in REQUIRED if k not in cols]
    if missing:
        raise IdentError(f"{path}: missing column(s) {', '.join(missing)} (need t, u, y)")
    numeric = {}
    for k in (*REQUIRED, "hold_hz", "exc", "filter_hz", "u_logged", "ref"):
        if k not in cols:
            continue
        col = np.asarray(cols[k])
        if col.dtype.kind not in "biuf":  # strings, objects, complex: not a signal
            raise IdentError(f"{path}: column {k} is not numeric (dtype {col.dtype})")
        numeric[k] = col.astype(float)
    hold = numeric.get("hold_hz", np.zeros(1)).reshape(-1)
    hold_hz = float(hold[0]) if hold.size and math.isfinite(hold[0]) else 0.0
    filt = numeric.get("filter_hz", np.zeros(1)).reshape(-1)
    filter_hz = float(filt[0]) if filt.size and math.isfinite(filt[0]) and filt[0] > 0 else 0.0
    exc = numeric.get("exc")
    # an excitation column that never moves (a pilot-flown record) is no instrument
    r = exc if exc is not None and exc.shape == numeric["u"].shape and np.ptp(exc) > 0 else None
    # the controller output as logged, where u is what the motors delivered (a campaign's)
    logged = numeric.get("u_logged")
    ref = numeric.get("ref")
    noise = None
    if "noise_f" in cols and "noise_psd" in cols:
        nf = np.asarray(cols["noise_f"], dtype=float).reshape(-1)
        npsd = np.asarray(cols["noise_psd"], dtype=float).reshape(-1)
        if nf.size and nf.shape == npsd.shape and np.all(np.isfinite(npsd)):
            noise = (nf, npsd)
    return IdData(
        t=numeric["t"], u=numeric["u"], y=numeric["y"], name=path.name, axis=axis,
        hold_ts=1.0 / hold_hz if hold_hz > 0 else 0.0, r=r, filter_hz=filter_hz,
        u_logged=logged if logged is not None and logged.shape == numeric["u"].shape else None,
        ref=ref if ref is not None and ref.shape == numeric["u"].shape and np.ptp(ref) > 0 else None,
        noise=noise,
    )  # fmt: skip


def read_csv(path: Path, axis: str | None = None) -> IdData:
    """Read a CSV file with a header row containing t, u and y."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise IdentError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise IdentError(f"{path}: not a text CSV file") from exc
    if len(rows) < 2:
        raise IdentError(f"{path}: no data rows")
    header = [h.strip().lower() for h in rows[0]]
    idx = {k: header.index(k) for k in REQUIRED if k in header}
    if len(idx) < len(REQUIRED):
        missing = [k for k in REQUIRED if k not in idx]
        raise IdentError(f"{path}: header lacks {', '.join(missing)} (need t, u, y)")
    cols: dict[str, list[float]] = {k: [] for k in REQUIRED}
    for line_no, row in enumerate(rows[1:], start=2):
        try:
            for k, i in idx.items():
                cols[k].append(float(row[i]))
        except (ValueError, IndexError) as exc:
            raise IdentError(f"{path}: bad value in data row {line_no}") from exc
    return _from_columns({k: np.array(v) for k, v in cols.items()}, path, axis)


def read_npz(path: Path, axis: str | None = None) -> IdData:
    """Read an NPZ archive with arrays t, u and y."""
    try:
        with np.load(path, allow_pickle=False) as z:
            cols = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError) as exc:
        raise IdentError(f"cannot read {path} as .npz: {exc}") from exc
    return _from_columns(cols, path, axis)


def read_data(path: str | Path, axis: str | None = None) -> IdData:
    """Read a ``.csv`` or ``.npz`` file into IdData."""
    path = Path(path)
    if not path.exists():
        raise IdentError(f"no such file: {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path, axis)
    if suffix == ".npz":
        return read_npz(path, axis)
    raise IdentError(f"{path}: unknown data format {suffix or '(none)'}, use .csv or .npz")


def read_campaign(
    directory: str | Path, axes: tuple[str, ...] | None = None
) -> tuple[dict[str, tuple[IdData, IdData | None]], dict[str, ContinuousModel]]:
    """Read a campaign directory's data sets and optional truths.

    Returns
    -------
    data, truths
        ``{axis: (estimation, validation or None)}`` for every axis that has an estimation
        file (or only ``axes``), and ``{axis: ContinuousModel}`` from the manifest.
    """
    root = Path(directory)
    sets = root / "datasets"
    if not sets.is_dir():
        raise IdentError(f"{root}: not a campaign directory (no datasets/ folder)")
    wanted = axes or AXES
    params = read_manifest_loop(root / "manifest.json")
    data: dict[str, tuple[IdData, IdData | None]] = {}
    for ax in wanted:
        est_path = sets / f"{ax}_est.npz"
        if not est_path.exists():
            if axes:
                raise IdentError(f"{root}: no {est_path.relative_to(root)}")
            continue
        val_path = sets / f"{ax}_val.npz"
        # the campaign runner starts every manoeuvre from trimmed hover (see IdData.at_trim)
        val = _campaign_record(val_path, ax, params) if val_path.exists() else None
        data[ax] = (_campaign_record(est_path, ax, params), val)
    if not data:
        raise IdentError(f"{root}: no datasets/<axis>_est.npz for {', '.join(wanted)}")
    return data, read_manifest_truth(root / "manifest.json")


def _campaign_record(path: Path, axis: str, flown: tuple[Any, dict] | None) -> IdData:
    """A campaign dataset from trimmed hover, with the loop it was flown in where known
    (``flown``: the profile and the vehicle's parameters, :func:`read_manifest_loop`)."""
    data = replace(read_npz(path, axis), at_trim=True)
    if flown is None or data.r is None:
        return data
    profile, params = flown
    try:
        with np.load(path, allow_pickle=False) as z:
            injection = str(z["input"]) if "input" in z.files else ""
            saturated = float(z["saturated"]) if "saturated" in z.files else 0.0
        if saturated > MAX_SATURATED_FOR_LOOP:
            # the known loop is the linear one: a controller at its limit is not it (the
            # thesis's yaw chirp, 20 % at the limit, gave an indirect model 5 dB off)
            return data
        loop = profile.loop_model().known_loop(params, axis, injection)
        return data if loop is None else replace(data, loop=loop)
    except IdentError:
        return data  # a loop this does not describe (yaw angle, a position hold): no indirect fit


def read_manifest_loop(path: Path) -> tuple[Any, dict] | None:
    """The profile and the vehicle's parameters from a campaign manifest whose autopilot
    hexagcs models the loop of (``Profile.loop_model``), else None.

    Only a loop model with a known loop (``LoopModel.known_loop``: hexa-sitl's) gives the
    indirect approach its controller; other autopilots' records get the methods that need
    no model of the controller.
    """
    from hexagcs.autopilots import manifest_profile

    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None  # read_manifest_truth says what is wrong with it
    entry = doc.get("autopilot") if isinstance(doc, dict) else None
    if not isinstance(entry, dict) or not isinstance(entry.get("profile"), str):
        return None
    params = doc.get("parameters")
    profile = manifest_profile(doc)
    if profile.loop_model() is None or not isinstance(params, dict):
        return None
    return profile, params


def read_manifest_truth(path: Path) -> dict[str, ContinuousModel]:
    """The optional ``"truth"`` entry of a campaign manifest (empty if absent)."""
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise IdentError(f"{path}: unreadable manifest ({exc})") from exc
    truth = doc.get("truth") if isinstance(doc, dict) else None
    if not isinstance(truth, dict):
        return {}
    out = {}
    for ax, tf in truth.items():
        try:
            out[ax] = ContinuousModel.from_dict(tf, f"{path}: truth for {ax}")
        except FileFormatError as exc:
            raise IdentError(str(exc)) from exc
    return out
