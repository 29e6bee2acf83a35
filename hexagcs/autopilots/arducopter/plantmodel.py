"""ArduCopter's roll and pitch rate plant with its gyro filter known: the design model.

The rate ArduCopter's rate loop feeds back (RATE.R, what identification fits) is the gyro
behind its two-pole Butterworth low-pass ``INS_GYRO_FILTER`` (20 Hz by default),
F(s) = ω²/(s² + √2·ω·s + ω²). The identification campaign's chirps stop at 10 Hz and
its datasets are at 100 Hz, while the roll and pitch loops that hexagcs designs cross
over at 10–11 Hz, where F alone lags by 40–45°. A model fitted without F in its
structure (a P2 and a delay, an OE or ARX at 100 Hz) follows the lag to about 8 Hz and
then falls behind it: on the SITL hexarotor the P2 designed on lagged the response
measured at the loop rate (the excitation as instrument) by 4.5° at 6 Hz, 6–8° at 10 Hz
and 10–12° at 11 Hz, and promised a phase margin of 56° where the loop had 44–46°: the
verification flew 41 % where the prediction on the P2 said 32 %.

Here F is taken from the vehicle's parameter and only what is before it is fitted: the
frequency response from the rate controller's output to the rate with the campaign's
excitation as instrument (:func:`hexagcs.ident.closedloop.excitation_response`, P_ry/P_ru)
is divided by F and fitted with one pole (the body's weak damping behind the motors) and
a delay (:func:`hexagcs.ident.closedloop.fit_tf`), and F is multiplied back. The input is
taken as held at the loop rate (the dataset's ``hold_ts``), the hold the rate loop's
simulation adds itself, so the model is the plant behind that hold with no intersample
correction to add. On the same campaign this model fits the validation record at 98.1 %
(the P2 97.8 %) and its prediction of the verification step, 39.5 %, is within 1.6
points of both steps flown.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from hexagcs.continuous import ContinuousModel
from hexagcs.errors import HexaError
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
from hexagcs.ident.structures import Structure, register

STRUCTURE = "gyrofd"
#: Poles fitted before the gyro filter: the body's (its weak aerodynamic damping) with the
#: motors' lag, which on the SITL's motors is too fast to resolve.
POLES = 1
#: Axes designed on this model. Yaw's loop crosses over at 1–2 Hz, where the gyro filter
#: lags by a few degrees that every model fitted to the chirps has (its prediction met the
#: flight within 0.3 points).
AXES = ("roll", "pitch")


def gyro_filter_den(fc_hz: float) -> np.ndarray:
    """s² + √2·ω·s + ω² (ω = 2π·``fc_hz``): the denominator of F(s) = ω²/(…)."""
    w = 2.0 * math.pi * float(fc_hz)
    return np.array([1.0, math.sqrt(2.0) * w, w * w])


def gyro_filter_response(f_hz: np.ndarray, fc_hz: float) -> np.ndarray:
    """F(j2πf) of the gyro's two-pole Butterworth low-pass at ``fc_hz``."""
    w = 2.0 * math.pi * float(fc_hz)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return w * w / np.polyval(gyro_filter_den(fc_hz), s)


def with_gyro_filter(num, den, delay: float, fc_hz: float) -> ContinuousModel:
    """N(s)/D(s)·e^(−Td s) followed by F(s) at ``fc_hz``."""
    w2 = (2.0 * math.pi * float(fc_hz)) ** 2
    return ContinuousModel(
        np.asarray(num, dtype=float) * w2,
        np.polymul(np.asarray(den, dtype=float), gyro_filter_den(fc_hz)),
        max(float(delay), 0.0),
    )


def _continuous_at(model: Model, theta: np.ndarray) -> ContinuousModel:
    o = model.orders
    num, den, delay = tf_from_theta(theta, int(o["np"]), int(o["nz"]), float(o["w0"]))
    return with_gyro_filter(num, den, delay, float(o["fc"]))


def _whole_record_only(u, y, ts, orders, axis):
    raise IdentError(f"{STRUCTURE} is fitted from a whole record with its excitation")


register(
    Structure(
        STRUCTURE,
        ("np", "nz", "fc"),
        ("b", "f"),
        _whole_record_only,
        needs=("r",),
        continuous_at=_continuous_at,
        method="frequency-domain fit of P_ry/P_ru behind the known gyro filter",
    )
)


def sampled_form(g: ContinuousModel, ts: float, hold_ts: float) -> tuple[np.ndarray, np.ndarray]:
    """b, f of ``g`` for a record at ``ts`` resampled from an input held at ``hold_ts``.

    Read as held for a whole sample, such a record's input runs (ts − hold_ts)/2 behind
    the one the vehicle held: the sampled model leads ``g`` by that, a delay of
    ``g.delay`` − (ts − hold_ts)/2. Where that is negative, the model is discretised a
    sample later and its first (zero) coefficient of b dropped."""
    delay = g.delay - 0.5 * max(ts - hold_ts, 0.0)
    if delay >= 0.0:
        return c2d_zoh(g.num, g.den, delay, ts)
    b, f = c2d_zoh(g.num, g.den, delay + ts, ts)
    return np.asarray(b[1:], dtype=float), np.asarray(f, dtype=float)


def fit_behind_gyro_filter(
    data: IdData,
    fc_hz: float,
    band_hz: tuple[float, float] | None = None,
    n_poles: int = POLES,
) -> Model:
    """The plant before the gyro filter fitted to ``data``'s frequency response (the
    excitation as instrument), F at ``fc_hz`` multiplied back (module docstring).

    Raises
    ------
    IdentError
        Without an excitation, a filter cut-off or enough coherent frequencies.
    """
    if data.r is None:
        raise IdentError(f"{STRUCTURE} needs the excitation the record was flown with")
    if not (fc_hz > 0.0 and math.isfinite(fc_hz)):
        raise IdentError(f"{STRUCTURE} needs the gyro filter's cut-off, got {fc_hz}")
    est = fit_band(excitation_response(data.u, data.y, data.r, data.fs), band_hz)
    hold = data.hold_ts if 0.0 < data.hold_ts < data.Ts else data.Ts
    fit = fit_tf(est.f, est.H / gyro_filter_response(est.f, fc_hz), est.weight, n_poles, 0,
                 hold_ts=hold)  # fmt: skip
    g = with_gyro_filter(fit.num, fit.den, fit.delay, fc_hz)
    whole = TfFit(g.num, g.den, g.delay, fit.theta, fit.names, fit.covariance, fit.w0,
                  n_poles + 2, 0, fit.cost)  # fmt: skip
    model = tf_model(whole, data.Ts, STRUCTURE, data.axis, data.N)
    model.b, model.f = sampled_form(g, data.Ts, hold)
    model.orders = {"np": n_poles, "nz": 0, "fc": int(round(fc_hz)), "w0": fit.w0}
    return model


def design_models(
    raw_est: IdData,
    est: IdData,
    val: IdData,
    params: Mapping[str, float],
    axis: str,
    band_hz: tuple[float, float] | None = None,
) -> list[Model]:
    """The model roll and pitch are designed on (:func:`fit_behind_gyro_filter` of
    ``raw_est`` for the vehicle's ``INS_GYRO_FILTER``), its fits filled in on the prepared
    records ``est`` and ``val`` (``band_hz``: identification's band); none for yaw, with the filter off or without an
    excitation."""
    from hexagcs.ident.pipeline import evaluate

    fc = float(params.get("INS_GYRO_FILTER", 20.0))
    if axis not in AXES or not fc > 0.0 or raw_est.r is None:
        return []
    try:
        model = fit_behind_gyro_filter(raw_est, fc, band_hz)
        continuous = model.continuous
        evaluate(model, est, val)
    except HexaError:
        return []
    model.continuous = continuous
    return [model]
