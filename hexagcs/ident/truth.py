"""Comparison of an identified model with the true plant over a frequency band.

The simulator knows its linearised plant; identification is judged by how close the
model's frequency response comes to it where the experiment excited the system.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hexagcs.ident.d2c import d2c
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel, Model

Truth = Callable[[np.ndarray], np.ndarray]


@dataclass
class TruthComparison:
    """Model against truth on a frequency grid.

    Attributes
    ----------
    f
        Frequencies in Hz (log-spaced over the band), for plotting.
    model, truth
        Complex responses at ``f``.
    mag_err_db
        20·log10|G_model/G_true| in dB.
    phase_err_deg
        arg(G_model/G_true) in degrees, wrapped to (−180, 180].
    domain
        ``"continuous"``: the model's ZOH continuous equivalent against G_true(jω);
        ``"discrete"``: the sampled model against a discrete truth at z = e^{jωTs}.
    """

    f: np.ndarray
    model: np.ndarray
    truth: np.ndarray
    mag_err_db: np.ndarray
    phase_err_deg: np.ndarray
    domain: str

    @property
    def mag_max_db(self) -> float:
        return float(np.max(np.abs(self.mag_err_db)))

    @property
    def mag_rms_db(self) -> float:
        return float(np.sqrt(np.mean(self.mag_err_db**2)))

    @property
    def phase_max_deg(self) -> float:
        return float(np.max(np.abs(self.phase_err_deg)))

    @property
    def phase_rms_deg(self) -> float:
        return float(np.sqrt(np.mean(self.phase_err_deg**2)))

    def summary(self) -> dict[str, float]:
        return {
            "mag_max_db": self.mag_max_db, "mag_rms_db": self.mag_rms_db,
            "phase_max_deg": self.phase_max_deg, "phase_rms_deg": self.phase_rms_deg,
        }  # fmt: skip


def truth_response(truth: object, f: np.ndarray) -> tuple[np.ndarray, float]:
    """Evaluate a truth at ``f`` (Hz). Returns the response and its sample time (0: continuous).

    Accepted: a python-control ``TransferFunction``/``StateSpace`` (continuous, or discrete
    with ``dt > 0``; a delay as a Padé factor), a ``ContinuousModel``, or any callable taking
    frequencies in Hz and returning the complex response.
    """
    w = 2 * np.pi * np.asarray(f, dtype=float)
    if isinstance(truth, ContinuousModel):
        return truth.freqresp(w), 0.0
    dt = getattr(truth, "dt", None)
    if hasattr(truth, "frequency_response") and hasattr(truth, "dt"):
        if dt is True:
            raise IdentError("a discrete truth needs its sample time (dt), not dt=True")
        h = np.asarray(truth.frequency_response(w).complex).reshape(-1)
        return h, float(dt or 0.0)
    if callable(truth):
        return np.asarray(truth(np.asarray(f, dtype=float)), dtype=complex).reshape(-1), 0.0
    raise IdentError(f"truth must be a transfer function or a callable, got {type(truth).__name__}")


def compare_to_truth(
    model: Model,
    truth: object,
    f_band: tuple[float, float],
    n: int = 200,
    hold_ts: float = 0.0,
) -> TruthComparison:
    """Magnitude (dB) and phase (deg) error of ``model`` against ``truth`` over ``f_band`` (Hz).

    A continuous truth is compared with the model's continuous ZOH equivalent (``d2c``, or
    the process model itself): the sampled model's own response at e^{jωTs} differs from the
    plant by the hold's half-sample lag, which is no identification error. A discrete truth is
    compared with the sampled model directly. ``hold_ts``: the input's hold when shorter than
    the model's sample time (see ``IdData.hold_ts``); the sampled model is then compared with
    the truth seen through that hold.
    """
    lo, hi = f_band
    if not 0 < lo < hi:
        raise IdentError(f"frequency band must satisfy 0 < low < high, got {f_band}")
    f = np.geomspace(lo, hi, n)
    w = 2 * np.pi * f
    h_true, dt = truth_response(truth, f)
    if dt:
        h_model, domain = model.freqresp(w), "discrete"
    else:
        try:
            cont = model.continuous if model.continuous is not None else d2c(model)
        except IdentError:
            cont = None
        if cont is not None:
            h_model, domain = cont.freqresp(w), "continuous"
        else:
            # No continuous equivalent (a pole on the negative real axis): compare the
            # sampled model with the truth seen through the zero-order hold instead.
            ts = hold_ts if 0.0 < hold_ts < model.Ts else model.Ts
            zoh = (1 - np.exp(-1j * w * ts)) / (1j * w * ts)
            h_model, domain = model.freqresp(w), "discrete"
            h_true = h_true * zoh
    ratio = h_model / h_true
    return TruthComparison(
        f=f, model=h_model, truth=h_true, mag_err_db=20 * np.log10(np.abs(ratio)),
        phase_err_deg=np.degrees(np.angle(ratio)), domain=domain,
    )  # fmt: skip
