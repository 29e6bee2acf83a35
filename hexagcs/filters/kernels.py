"""Compiled inner loops of the digital filters.

A notch that follows the throttle changes its coefficients every few samples (ArduPilot
updates it at the loop's notch rate), so scipy's ``lfilter`` is called once per update:
re-filtering a campaign's log that way took ten seconds of a tune for a few hundred
thousand samples. This runs the same direct form I sample by sample, compiled; the tests
hold it against a plain per-sample reference (``tests/test_filters_digital.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def df1_segments(x, b, den, starts):  # pragma: no cover  (compiled)
    """``x`` through one biquad whose coefficients ``b[k]``, ``den[k]`` (``den[k, 0]`` = 1)
    hold from sample ``starts[k]`` to the next start; the past two inputs and outputs carry
    over every change (direct form I). The history starts filled with ``x[0]``, as
    ArduPilot's first sample fills it."""
    y = np.empty_like(x)
    n = x.size
    x1 = x2 = y1 = y2 = x[0]
    for k in range(starts.size):
        s = starts[k]
        e = starts[k + 1] if k + 1 < starts.size else n
        b0, b1, b2 = b[k, 0], b[k, 1], b[k, 2]
        a1, a2 = den[k, 1], den[k, 2]
        for i in range(s, e):
            xi = x[i]
            yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            x2, x1, y2, y1 = x1, xi, y1, yi
            y[i] = yi
    return y
