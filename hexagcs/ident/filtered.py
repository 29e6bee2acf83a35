"""A plant fitted behind a known two-pole low-pass on its measured output (``gyrofd``).

An autopilot's rate loop feeds back the gyro behind a low-pass whose cut-off is one of
its parameters (ArduCopter's ``INS_GYRO_FILTER``: a two-pole Butterworth,
F(s) = ω²/(s² + √2·ω·s + ω²)). Where the loop crosses over near the top of the band a
campaign excited, a model fitted without F in its structure follows F's lag only as far
as the data reach. Here F is known: the frequency response from the controller output to
the measured rate with the excitation as instrument
(:func:`hexagcs.ident.closedloop.excitation_response`, P_ry/P_ru) is divided by F, what
is before it is fitted with ``np`` poles, ``nz`` zeros and a delay
(:func:`hexagcs.ident.closedloop.fit_tf`), and F is multiplied back. The input is taken
as held at the rate it was held on the vehicle (the record's ``hold_ts``, the loop's),
the hold a simulation of the loop adds itself, so the continuous model needs no
intersample correction.
"""

from __future__ import annotations

import math

import numpy as np

from hexagcs.continuous import ContinuousModel
from hexagcs.ident.closedloop import (
    TfFit,
    excitation_response,
    fit_band,
    fit_tf,
    tf_from_theta,
    tf_model,
)
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model
from hexagcs.ident.preprocess import IdData

STRUCTURE = "gyrofd"
STABLE = True


def lowpass_den(fc_hz: float) -> np.ndarray:
    """s² + √2·ω·s + ω² (ω = 2π·``fc_hz``): the denominator of F(s) = ω²/(…)."""
    w = 2.0 * math.pi * float(fc_hz)
    return np.array([1.0, math.sqrt(2.0) * w, w * w])


def lowpass_response(f_hz: np.ndarray, fc_hz: float) -> np.ndarray:
    """F(j2πf) of the two-pole Butterworth low-pass at ``fc_hz``."""
    w = 2.0 * math.pi * float(fc_hz)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return w * w / np.polyval(lowpass_den(fc_hz), s)


def with_lowpass(num, den, delay: float, fc_hz: float) -> ContinuousModel:
    """N(s)/D(s)·e^(−Td s) followed by F(s) at ``fc_hz``."""
    w2 = (2.0 * math.pi * float(fc_hz)) ** 2
    return ContinuousModel(
        np.asarray(num, dtype=float) * w2,
        np.polymul(np.asarray(den, dtype=float), lowpass_den(fc_hz)),
        max(float(delay), 0.0),
    )


def continuous_at(model: Model, theta: np.ndarray) -> ContinuousModel:
    """The continuous ``gyrofd`` model for the fitted parameters ``theta`` (the
    uncertainty module's map)."""
    o = model.orders
    num, den, delay = tf_from_theta(theta, int(o["np"]), int(o["nz"]), float(o["w0"]))
    return with_lowpass(num, den, delay, float(o["fc"]))


def sampled_form(g: ContinuousModel, ts: float, hold_ts: float) -> tuple[np.ndarray, np.ndarray]:
    """b, f of ``g`` for a record at ``ts`` resampled from an input held at ``hold_ts``.

    Read as held for a whole sample, such a record's input runs (ts − hold_ts)/2 behind
    the one the vehicle held: the sampled model leads ``g`` by that, a delay of
    ``g.delay`` − (ts − hold_ts)/2. Where that is negative, the model is discretised a
    sample later and the first (zero) coefficient of b dropped."""
    delay = g.delay - 0.5 * max(ts - hold_ts, 0.0)
    if delay >= 0.0:
        return c2d_zoh(g.num, g.den, delay, ts)
    b, f = c2d_zoh(g.num, g.den, delay + ts, ts)
    return np.asarray(b[1:], dtype=float), np.asarray(f, dtype=float)


def fit_behind_lowpass(
    data: IdData,
    fc_hz: float,
    band_hz: tuple[float, float] | None = None,
    n_poles: int = 1,
    n_zeros: int = 0,
) -> Model:
    """The plant before the low-pass at ``fc_hz`` fitted to ``data``'s frequency response
    (the excitation as instrument), the low-pass multiplied back (module docstring).

    Raises
    ------
    IdentError
        Without an excitation, a cut-off or enough coherent frequencies.
    """
    if data.r is None:
        raise IdentError(f"{STRUCTURE} needs the excitation the record was flown with")
    if not (fc_hz > 0.0 and math.isfinite(fc_hz)):
        raise IdentError(f"{STRUCTURE} needs the filter's cut-off, got {fc_hz}")
    est = fit_band(excitation_response(data.u, data.y, data.r, data.fs), band_hz)
    hold = data.hold_ts if 0.0 < data.hold_ts < data.Ts else data.Ts
    before = est.H / lowpass_response(est.f, fc_hz)
    fit = fit_tf(est.f, before, est.weight, n_poles, n_zeros, hold_ts=hold, stable=STABLE)
    g = with_lowpass(fit.num, fit.den, fit.delay, fc_hz)
    whole = TfFit(g.num, g.den, g.delay, fit.theta, fit.names, fit.covariance, fit.w0,
                  n_poles + 2, n_zeros, fit.cost)  # fmt: skip
    model = tf_model(whole, data.Ts, STRUCTURE, data.axis, data.N)
    model.b, model.f = sampled_form(g, data.Ts, hold)
    model.orders = {"np": n_poles, "nz": n_zeros, "fc": int(round(fc_hz)), "w0": fit.w0}
    return model


def whole_record_only(u, y, ts, orders, axis):
    """The estimator slot of the registry: ``gyrofd`` is fitted by
    :func:`fit_behind_lowpass` for an autopilot's profile, which knows the filter."""
    raise IdentError(
        f"{STRUCTURE} is fitted by an autopilot's profile that knows its gyro filter "
        "(hexagcs autotune and tune on an ArduCopter campaign), not by hexagcs ident"
    )
