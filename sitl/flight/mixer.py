"""Rotor mapping and scaling (§4.3.5): virtual controls → rotor signals → PWM.

(4.16) generalised to any frame by :func:`sitl.model.airframe.mixer_matrix`; the rotor
signals u_i ∈ [−100, 100] map linearly onto 1000–2000 µs.
"""

from __future__ import annotations

from numba import njit

PWM_PER_UNIT = 5.0  # (2000 − 1000) µs / (100 − (−100))
PWM_MID = 1500.0


@njit(cache=True)
def mix(mixer, up: float, uq: float, ur: float, uw: float, pwm_out) -> None:
    """(4.16): u = M·[Up, Uq, Ur] + Uw, each u_i clipped to ±100, then scaled to µs."""
    for i in range(mixer.shape[0]):
        u = mixer[i, 0] * up + mixer[i, 1] * uq + mixer[i, 2] * ur + mixer[i, 3] * uw
        if u > 100.0:
            u = 100.0
        elif u < -100.0:
            u = -100.0
        pwm_out[i] = PWM_MID + PWM_PER_UNIT * u
