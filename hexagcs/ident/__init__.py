"""System identification of attitude-rate dynamics (thesis chapter 5, Appendix B).

Arrays in, arrays and small dataclasses out. The usual path is ``identify(IdData(...))``;
the pieces are importable on their own. ``write_report`` (matplotlib) is imported on first
use so that the numerical part loads without a plotting library.
"""

from __future__ import annotations

from hexagcs.ident.arx import arx
from hexagcs.ident.d2c import c2d_zoh, d2c, d2c_tf
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel, Model
from hexagcs.ident.modelfile import load_model, save_model, to_summary_dict
from hexagcs.ident.orders import select_orders
from hexagcs.ident.pem import armax, bj, oe
from hexagcs.ident.pipeline import IdentResult, identify
from hexagcs.ident.preprocess import IdData, detrend, lowpass, prepare, resample, split
from hexagcs.ident.process import procest
from hexagcs.ident.spectra import coherence, frequency_response, psd
from hexagcs.ident.truth import compare_to_truth
from hexagcs.ident.validate import (
    compare,
    fit_percent,
    poles_zeros,
    predict,
    residual_analysis,
    residuals,
    simulate,
)

__all__ = [
    "ContinuousModel", "IdData", "IdentError", "IdentResult", "Model", "armax", "arx", "bj",
    "c2d_zoh", "coherence", "compare", "compare_to_truth", "d2c", "d2c_tf", "detrend",
    "fit_percent", "frequency_response", "identify", "load_model", "lowpass", "oe",
    "poles_zeros", "predict", "prepare", "procest", "psd", "resample", "residual_analysis",
    "residuals", "save_model", "select_orders", "simulate", "split", "to_summary_dict",
    "write_report",
]  # fmt: skip


def __getattr__(name: str):
    if name == "write_report":
        from hexagcs.ident.report import write_report

        return write_report
    raise AttributeError(f"module 'hexagcs.ident' has no attribute {name!r}")
