"""Synthetic identification data: the thesis's excitation through a known plant.

Used by the tests, the benchmark and the documentation examples; the simulator produces
real campaign data.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import signal

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.preprocess import IdData
from sitl.flight.excitation import chirp

#: Continuous roll-rate model (5.5) identified in simulation (rad/s per unit virtual control).
ROLL_RATE_TF = ((8.649,), (1.0, 4.303, 0.6024))
#: Continuous yaw-rate model (5.7).
YAW_RATE_TF = ((0.004117, 0.273), (1.0, 3.081, 0.6985))


def exp_chirp(
    f0: float, f1: float, duration: float, fs: float, amplitude: float = 1.0,
    noise: float = 0.1, seed: int = 0,
) -> np.ndarray:  # fmt: skip
    """Exponential sweep from ``f0`` to ``f1`` Hz (thesis §5.2.1), sampled at ``fs``.

    The vehicle's own chirp (:func:`sitl.flight.excitation.chirp`: one full period at
    ``f0``, then f(t) = f0·(f1/f0)^(t/T)), with Gaussian noise of standard deviation
    ``noise``·amplitude added (Fig. 5.1).
    """
    n = int(round(duration * fs))
    t = np.arange(n) / fs
    rng = np.random.default_rng(seed)
    return amplitude * (chirp(t, f0, f1, duration) + noise * rng.standard_normal(n))


def plant_data(
    u: np.ndarray, Ts: float, num: Sequence[float] = ROLL_RATE_TF[0],
    den: Sequence[float] = ROLL_RATE_TF[1], delay: float = 0.0,
    noise_std: float = 0.0, seed: int = 1, axis: str | None = None, name: str = "synthetic",
) -> IdData:  # fmt: skip
    """Output of the continuous plant num/den·e^{−delay·s} driven by ``u`` through a ZOH,
    plus white measurement noise of standard deviation ``noise_std``."""
    b, f = c2d_zoh(num, den, delay, Ts)
    y = signal.lfilter(b, f, u)
    if noise_std:
        y = y + noise_std * np.random.default_rng(seed).standard_normal(y.size)
    return IdData.from_arrays(u, y, Ts, axis=axis, name=name)
