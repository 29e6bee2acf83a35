"""Exponential throttle map (4.11)–(4.12) of the manual-throttle mode.

(4.11): Uw = c1·(exp(c2·(RC − Rmin)/Rmax) − 1) − Ulim. The printed (4.12) is garbled
(REFERENCE.md §2); c1 follows from the end-point condition that Rmax maps to +Ulim:

    c1 = 2·Ulim / (exp(c2·(Rmax − Rmin)/Rmax) − 1)

hexagcs normalises the stick to RC ∈ [0, 1] (Rmin = 0, Rmax = 1). c2 → 0 is the linear
map; larger c2 gives finer control at low throttle.
"""

from __future__ import annotations

import math

from numba import njit

from sitl.params import Param, declare

PARAMS = declare(
    Param("THR_EXPO", 0.5, 0.0, 5.0, "", "throttle curve exponent c2 of (4.11)"),
    Param("THR_ULIM", 100.0, 10.0, 100.0, "%", "virtual throttle limit Ulim of (4.11)"),
)


@njit(cache=True)
def throttle_c1(c2: float, u_lim: float, r_min: float = 0.0, r_max: float = 1.0) -> float:
    """c1 from the end points of (4.11), replacing the garbled (4.12)."""
    span = c2 * (r_max - r_min) / r_max
    if span < 1e-9:
        return 2.0 * u_lim / ((r_max - r_min) / r_max)  # linear limit, c1·c2 → 2 Ulim
    return 2.0 * u_lim / (math.exp(span) - 1.0)


@njit(cache=True)
def throttle_map(rc: float, c2: float, u_lim: float) -> float:
    """(4.11) with RC ∈ [0, 1]: 0 → −Ulim, 1 → +Ulim, monotonic in between."""
    if rc < 0.0:
        rc = 0.0
    elif rc > 1.0:
        rc = 1.0
    if c2 < 1e-9:
        return 2.0 * u_lim * rc - u_lim
    return throttle_c1(c2, u_lim) * (math.exp(c2 * rc) - 1.0) - u_lim


def throttle_for(u_w: float, c2: float, u_lim: float) -> float:
    """Inverse of (4.11): the stick position RC ∈ [0, 1] that gives ``u_w``."""
    if c2 < 1e-9:
        return (u_w + u_lim) / (2.0 * u_lim)
    return math.log((u_w + u_lim) / throttle_c1(c2, u_lim) + 1.0) / c2
