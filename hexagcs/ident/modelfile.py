"""Model files: one JSON document per model, written atomically.

Layout (``"format": "hexagcs-ident-model"``, ``"version": 1``)::

    {"format", "version", "axis", "structure", "orders", "Ts",
     "discrete": {"a", "b", "c", "d", "f"},          # powers of z⁻¹, MATLAB convention
     "continuous": {"num", "den", "delay"} | null,  # descending powers of s, delay in s
     "continuous_uncertainty": {"num_std", "den_std", "covariance"} | null,
     "params", "param_names", "covariance", "std", "noise_variance", "loss", "n_samples",
     "fit_est", "fit_sim", "fit_pred", "k_pred", "fit_initial", "converged"}

``continuous_uncertainty`` is the parameter covariance carried through d2c to the
continuous coefficients ``[num…, den[1:]…]`` (``hexagcs.ident.uncertainty``); it is
written for the reader and recomputed from ``covariance`` when a model is loaded.
``fit_initial`` says how the fits' model output started (``validate.INITIAL_LABELS``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from hexagcs import jsontext
from hexagcs.errors import FileFormatError
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.structures import get as get_structure
from sitl.fileio import atomic_write_text

FORMAT = "hexagcs-ident-model"
VERSION = 1


def _num(x: float | None) -> float | None:
    # JSON has no NaN/inf; null says "not available"
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _list(a: np.ndarray) -> list:
    return [_num(v) for v in np.asarray(a, dtype=float).reshape(-1)]


def _continuous_dict(c: ContinuousModel | None) -> dict | None:
    return None if c is None else c.to_dict()


def to_summary_dict(model: Model) -> dict:
    """The short description ``--json`` prints.

    Keys ``axis, structure, orders, Ts, a, b, c, d, f, fit_sim, fit_pred, fit_initial,
    continuous`` and, for a model with an unstable pole, ``unstable``, ``diverges`` and
    ``fit_window``; polynomials the structure does not estimate (identically 1), fits not
    computed and a missing continuous equivalent are left out; ``axis`` is null when unknown.
    """
    out: dict = {"axis": model.axis, "structure": model.structure, "orders": dict(model.orders)}
    out["Ts"] = model.Ts
    free = get_structure(model.structure).free
    for name in "abcdf":
        if name in free:
            out[name] = _list(getattr(model, name))
    for key in ("fit_sim", "fit_pred"):
        if getattr(model, key) is not None:
            out[key] = _num(getattr(model, key))
    if model.fit_initial is not None:
        out["fit_initial"] = model.fit_initial
    if model.continuous is not None:
        out["continuous"] = _continuous_dict(model.continuous)
    if model.unstable:
        out["unstable"] = True
        out["diverges"] = bool(model.diverges)
        out["fit_window"] = _num(model.fit_window)
    return out


def _continuous_uncertainty(model: Model) -> dict | None:
    """Standard deviations and covariance of the continuous coefficients, carried from the
    parameter covariance through d2c (None where there is no covariance)."""
    from hexagcs.ident.errors import IdentError
    from hexagcs.ident.uncertainty import continuous_covariance

    if model.continuous is None or model.covariance is None:
        return None
    try:
        unc = continuous_covariance(model)
    except (ValueError, IdentError, np.linalg.LinAlgError):
        return None
    d = unc.as_dict()
    return {k: [_list(r) for r in v] if k == "covariance" else _list(v) for k, v in d.items()}


def to_dict(model: Model) -> dict:
    """Everything needed to rebuild the model (see the module docstring)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "axis": model.axis,
        "structure": model.structure,
        "orders": dict(model.orders),
        "Ts": model.Ts,
        "discrete": {name: _list(getattr(model, name)) for name in "abcdf"},
        "continuous": _continuous_dict(model.continuous),
        "continuous_uncertainty": _continuous_uncertainty(model),
        "params": _list(model.params),
        "param_names": list(model.param_names),
        "covariance": None if model.covariance is None else [_list(r) for r in model.covariance],
        "std": _list(model.std),
        "noise_variance": _num(model.noise_variance),
        "loss": _num(model.loss),
        "n_samples": model.n_samples,
        "fit_est": _num(model.fit_est),
        "fit_sim": _num(model.fit_sim),
        "fit_pred": _num(model.fit_pred),
        "k_pred": model.k_pred,
        "fit_initial": model.fit_initial,
        "converged": model.converged,
    }


def from_dict(doc: dict, source: str = "model") -> Model:
    """Rebuild a Model from ``to_dict`` output; IdentError if the document is not one."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise IdentError(f"{source}: not a {FORMAT} document")
    if doc.get("version") != VERSION:
        raise IdentError(f"{source}: unsupported model file version {doc.get('version')!r}")
    try:
        disc = doc["discrete"]
        cont = doc.get("continuous")

        def arr(x):
            return np.array([np.nan if v is None else v for v in x], dtype=float)

        cov = doc.get("covariance")
        return Model(
            structure=doc["structure"], orders=dict(doc["orders"]), Ts=float(doc["Ts"]),
            a=arr(disc["a"]), b=arr(disc["b"]), c=arr(disc["c"]), d=arr(disc["d"]),
            f=arr(disc["f"]), params=arr(doc.get("params", [])),
            param_names=list(doc.get("param_names", [])),
            covariance=None if cov is None else np.array([arr(r) for r in cov]),
            noise_variance=_nan(doc.get("noise_variance")), loss=_nan(doc.get("loss")),
            n_samples=int(doc.get("n_samples", 0)), axis=doc.get("axis"),
            continuous=None if cont is None else ContinuousModel.from_dict(cont, source),
            fit_est=doc.get("fit_est"), fit_sim=doc.get("fit_sim"), fit_pred=doc.get("fit_pred"),
            k_pred=doc.get("k_pred"), fit_initial=doc.get("fit_initial"),
            converged=doc.get("converged"),
        )  # fmt: skip
    except (KeyError, TypeError, ValueError) as exc:
        raise IdentError(f"{source}: malformed model file ({exc})") from exc
    except FileFormatError as exc:
        raise IdentError(str(exc)) from exc


def _nan(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def save_model(path: str | os.PathLike, model: Model) -> Path:
    """Write ``model`` as JSON to ``path`` atomically (temporary file, fsync, os.replace), so
    a reader never sees half a file. Returns the path."""
    atomic_write_text(Path(path), jsontext.dumps(to_dict(model), indent=2) + "\n")
    return Path(path)


def load_model(path: str | os.PathLike) -> Model:
    """Read a model written by ``save_model``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise IdentError(f"cannot read model file {path}: {exc.strerror or exc}") from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise IdentError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from exc
    return from_dict(doc, str(path))
