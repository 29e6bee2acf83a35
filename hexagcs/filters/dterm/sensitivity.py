"""The gyro in hover as other gains would fly it: reshaped by the loop's change of
sensitivity.

The gyro in a closed loop is the sensitivity S = 1/(1 + L) times what disturbs it, so a
hover flown with one controller says what another would have measured through
|S_new / S_old|. Everything here is pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def reshaped(series: Sequence[np.ndarray], rate_hz: float,
             weight: Callable[[np.ndarray], np.ndarray]) -> list[np.ndarray]:  # fmt: skip
    """Each series with its spectrum's magnitude times ``weight`` (of the frequency in Hz),
    its phase kept: the series a loop of another sensitivity would have shown. The mean and
    the linear trend are taken out first (the FFT's wrap-around would make an edge of them)."""
    out = []
    for d in series:
        d = np.asarray(d, dtype=float)
        if d.size < 4:
            out.append(d)
            continue
        n = np.arange(d.size)
        d = d - np.polyval(np.polyfit(n, d, 1), n)
        f = np.fft.rfftfreq(d.size, 1.0 / rate_hz)
        out.append(np.fft.irfft(np.fft.rfft(d) * weight(f), n=d.size))
    return out


def sensitivity_change(plant: Any, new: Any, old: Any,
                       ratio_of: Callable[[np.ndarray], np.ndarray] | None = None,
                       ) -> Callable[[np.ndarray], np.ndarray]:  # fmt: skip
    """|S_new / S_old| as a function of the frequency (Hz): how much the gyro in hover
    changes when the controller ``old`` it was flown with becomes ``new`` (and the gyro
    filters change by ``ratio_of(ω)``,
    :func:`hexagcs.filters.joint.filter_change.gyro_change`).

    The gyro in a closed loop is the sensitivity S = 1/(1 + L) times what disturbs it (the
    sensor's noise, the motors' and the air's torques), L the loop as flown (the
    controller, its hold and the identified ``plant``, :func:`flown_loop_response`): on
    ArduCopter's SITL the D term's noise in hover is mostly the loop's own motion near
    its resonance (17-24 Hz, 10-20 dB over the gyro's floor, moving with the gains), not
    the sensor's noise. Above the loop's Nyquist frequency, and where L is not finite, the
    change is 1."""
    from hexagcs.tune.controllers.base import flown_loop_response

    def weight(f_hz: np.ndarray) -> np.ndarray:
        om = 2.0 * math.pi * np.maximum(np.asarray(f_hz, dtype=float), 1e-3)
        out = np.ones(om.size)
        on, ln = flown_loop_response(plant, new, om)
        oo, lo = flown_loop_response(plant, old, om)
        k = min(on.size, oo.size)
        if ratio_of is not None and k:
            ln = ln[:k] * ratio_of(on[:k])
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.abs((1.0 + lo[:k]) / (1.0 + ln[:k]))
        out[:k] = np.where(np.isfinite(w), w, 1.0)
        return out

    return weight
