"""ArduCopter's roll and pitch rate plant with its gyro filter known: the design model.

The rate ArduCopter's rate loop feeds back (RATE.R, what identification fits) is the gyro
behind its two-pole Butterworth low-pass ``INS_GYRO_FILTER`` (20 Hz by default). The
identification campaign's chirps stop at 10 Hz and its datasets are at 100 Hz, while the
roll and pitch loops that hexagcs designs cross over at 10–11 Hz, where the filter alone
lags by 40–45°. A model fitted without the filter in its structure (a P2 and a delay, an
OE or ARX at 100 Hz) follows its lag to about 8 Hz and then falls behind: on the SITL
hexarotor the P2 designed on lagged the response measured at the loop rate from the
campaign's log (the excitation as instrument) by 4.5° at 6 Hz, 6–8° at 10 Hz and 10–12°
at 11 Hz, and promised a phase margin of 56° where the loop had 44–46°; the verification
flew 41 % where the prediction on the P2 said 32 %.

Here the filter is taken from the vehicle's parameter and only what is before it is
fitted (:func:`hexagcs.ident.filtered.fit_behind_lowpass`: one pole, the body's weak
damping behind motors too fast to resolve, and a delay). On the same campaign that model
fits the validation record at 98.1 % (the P2 97.8 %), and its prediction of the
verification step, 39.5 %, is within 1.6 points of the steps flown.
"""

from __future__ import annotations

from collections.abc import Mapping

from hexagcs.errors import HexaError
from hexagcs.ident.filtered import fit_behind_lowpass
from hexagcs.ident.model import Model
from hexagcs.ident.preprocess import IdData

#: Poles fitted before the gyro filter.
POLES = 1
#: Axes designed on this model. Yaw's loop crosses over at 1–2 Hz, where the gyro filter
#: lags by a few degrees that the models fitted to the chirps have (its prediction met the
#: flight within 0.3 points).
AXES = ("roll", "pitch")


def design_models(
    raw_est: IdData,
    est: IdData,
    val: IdData,
    params: Mapping[str, float],
    axis: str,
    band_hz: tuple[float, float] | None = None,
) -> list[Model]:
    """The model roll and pitch are designed on (:func:`fit_behind_lowpass` of ``raw_est``
    at the vehicle's ``INS_GYRO_FILTER``), its fits filled in on the prepared records
    ``est`` and ``val`` (``band_hz``: identification's band); none for yaw, with the
    filter off, or without an excitation."""
    from hexagcs.ident.pipeline import evaluate

    fc = float(params.get("INS_GYRO_FILTER", 20.0))
    if axis not in AXES or not fc > 0.0 or raw_est.r is None:
        return []
    try:
        model = fit_behind_lowpass(raw_est, fc, band_hz, POLES)
        continuous = model.continuous
        evaluate(model, est, val)
    except HexaError:
        return []
    # evaluate keeps a model's own continuous form; set again in case it was recomputed
    model.continuous = continuous
    return [model]
