"""Excitation amplitudes and position hold chosen from the vehicle that flies them.

A mission's amplitudes are written for a vehicle with thrust to spare; a heavy vehicle, or
one on a nearly empty battery, hovers near full throttle and has little of its rotor range
left to turn with. Once the campaign hovers, the runner measures the hover throttle and
scales every amplitude by the thrust left (:func:`headroom_scale`), refuses a vehicle with
almost none, and says when its hover is not steady (:func:`hover_problem`: an altitude hold
that swings the throttle across its range leaves no thrust to excite the attitude either).
When the vehicle's own guard stops an excitation (hexa-sitl's ``SID_ANG_ERR``), or the
runner stops it because the vehicle sinks (:func:`height_floor`: at the top of its rotors'
range the attitude takes the thrust the height needs), the manoeuvre is flown again smaller
(:func:`after_guard`).

In steady wind the vehicle leans into it to hold its place; hexa-sitl's slow position loop
during the excitation (``SID_POSHOLD``, proportional only) then settles downwind of the
start. :func:`hold_scale` chooses that loop's gain scale from the lean measured in the hover,
so that the offset stays within a share of the mission's drift limit.

Pure functions: the runner calls them with what it measured.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Share of the rotor range above the hover that a mission's amplitudes are written for, and
#: that a vehicle needs to fly them as written: hexa-sitl's nominal vehicle hovers with
#: 0.42-0.46 of its rotors' range left (its throttle reports 9-15 %), above it.
HEADROOM_REF = 0.35
#: Below this share of the rotor range left above the hover, nothing is excited.
HEADROOM_MIN = 0.05
#: Throttle spread (10th to 90th percentile, share of its range) of a hover that is steady.
HOVER_SPREAD_MAX = 0.5
#: 90th percentile of the climb rate's magnitude (m/s) of a hover that is steady.
HOVER_CLIMB_MAX = 0.8
#: Factor on the amplitude each time the vehicle's guard stopped the manoeuvre.
GUARD_FACTOR = 0.5
#: Times a manoeuvre is flown again after its guard stopped it.
GUARD_RETRIES = 2
#: Height an excitation may lose, as a share of the mission's altitude (at least
#: :data:`HEIGHT_LOSS_MIN_M`), before the runner stops it.
HEIGHT_LOSS_SHARE = 0.25
HEIGHT_LOSS_MIN_M = 0.5
#: Shares of the mission's drift limit at which an excitation's position hold is raised in
#: flight, once each per manoeuvre (hexa-sitl: its gain scale doubled each time).
HOLD_RAISE_SHARES = (0.4, 0.55, 0.7)
#: Share of the mission's drift limit the position loop's steady offset in wind may take.
HOLD_DRIFT_SHARE = 0.1
G = 9.80665


def headroom_scale(headroom: float, ref: float = HEADROOM_REF) -> float:
    """Factor on a mission's amplitudes for a vehicle with ``headroom`` left.

    Parameters
    ----------
    headroom : float
        Share of the rotor range above the hover (0…1), from the measured hover throttle
        (:meth:`hexagcs.autopilots.base.Profile.thrust_headroom`).
    ref : float
        The headroom the mission's amplitudes are written for.

    Returns
    -------
    float
        ``min(1, headroom / ref)``: the differential thrust an excitation needs is
        proportional to its amplitude, so a vehicle with a quarter of the headroom gets a
        quarter of the amplitude. 0 below :data:`HEADROOM_MIN` (nothing to excite with).
    """
    if not math.isfinite(headroom) or headroom < HEADROOM_MIN:
        return 0.0
    return min(1.0, headroom / ref)


def hover_figures(
    throttle: Sequence[float], climb: Sequence[float]
) -> tuple[float, float, float] | None:
    """(10th and 90th percentile of ``throttle``, 90th percentile of ``|climb|``) of a hover,
    or None with fewer than 5 finite reports of either."""
    x = np.asarray(throttle, dtype=float)
    x = x[np.isfinite(x)]
    c = np.abs(np.asarray(climb, dtype=float))
    c = c[np.isfinite(c)]
    if x.size < 5 or c.size < 5:
        return None
    lo, hi = np.percentile(x, [10.0, 90.0])
    return float(lo), float(hi), float(np.percentile(c, 90.0))


def hover_problem(throttle: Sequence[float], climb: Sequence[float]) -> str | None:
    """Why a hover whose throttle reports were ``throttle`` (0…1) and climb rates ``climb``
    (m/s) is no place to excite the attitude from, or None.

    A throttle whose 10th and 90th percentiles lie more than :data:`HOVER_SPREAD_MAX` apart
    swings across its range, and a climb rate whose 90th percentile of magnitude exceeds
    :data:`HOVER_CLIMB_MAX` goes up and down: the altitude hold oscillates, at either end of
    the swing no differential thrust is left for the attitude, and each manoeuvre would
    start at another height.
    """
    figures = hover_figures(throttle, climb)
    if figures is None:
        return None
    lo, hi, up_down = figures
    if hi - lo <= HOVER_SPREAD_MAX and up_down <= HOVER_CLIMB_MAX:
        return None
    return (
        f"the hover is not steady: the throttle swings between {100 * lo:.0f} and "
        f"{100 * hi:.0f} % and the height moves at up to {up_down:.1f} m/s (its altitude hold "
        "oscillates), so no thrust is left to excite the attitude with; make the altitude "
        "hold steady first (slower integral and position gains for slow motors) and fly again"
    )


def after_guard(scale: float, retries_done: int) -> float | None:
    """The amplitude factor to fly a manoeuvre again with after the vehicle's guard stopped
    it at ``scale``, or None when it has been flown again :data:`GUARD_RETRIES` times."""
    if retries_done >= GUARD_RETRIES:
        return None
    return scale * GUARD_FACTOR


def height_floor(start_m: float, altitude_m: float) -> float:
    """The height (m) below which an excitation that began at ``start_m`` is stopped, on a
    mission flown at ``altitude_m``: :data:`HEIGHT_LOSS_SHARE` of it lower, at least
    :data:`HEIGHT_LOSS_MIN_M`."""
    return start_m - max(HEIGHT_LOSS_SHARE * altitude_m, HEIGHT_LOSS_MIN_M)


def hold_scale(
    lean_rad: float, pos_p: float, vel_p: float, max_drift_m: float, now: float
) -> float:
    """Gain scale of hexa-sitl's position loop during the excitation (``SID_POS_SCALE``).

    The loop commands an acceleration ``s·vel_p·(s·pos_p·d)`` for an offset ``d`` (both of
    its gains scaled by ``s``); holding against a wind that takes a lean ``lean_rad`` to
    resist, it settles where that equals ``g·tan(lean)``. The scale that keeps ``d`` within
    :data:`HOLD_DRIFT_SHARE` of ``max_drift_m`` is ``sqrt(g·tan(lean)/(pos_p·vel_p·d))``;
    never below the vehicle's own ``now`` (calm air keeps it) nor above 1 (LOITER's gains).
    """
    d = HOLD_DRIFT_SHARE * max_drift_m
    if not (pos_p > 0 and vel_p > 0 and d > 0) or not math.isfinite(lean_rad):
        return now
    need = math.sqrt(G * math.tan(min(abs(lean_rad), math.radians(45.0))) / (pos_p * vel_p * d))
    return float(min(max(need, now), 1.0))
