"""The discrete PID of the onboard rate loops, (4.3)–(4.5).

Backward Euler for the derivative with the filter of (4.2), whose time constant is K_D·µ:

    d[k] = K_D µ/(K_D µ + T_s) · d[k−1] + (e_d[k] − e_d[k−1])/(K_D µ + T_s)
    u[k] = K_P e[k] + K_I T_s Σ e + K_D d[k]

Options beyond the thesis (its §7.2): an integral with anti-windup (clamped to ±IMAX
and frozen while the output saturates in the direction it would push) and set-point
weights, the two-degree-of-freedom PID: the derivative acts on e_d = c·r − y (c = 1
differentiates the error, as the thesis did; c = 0 only the measurement, which avoids the
kick on pilot steps) and the proportional term on e_p = b·r − y (b = 1 as the thesis).
The integral always acts on the error e = r − y, so the loop still settles on r; the
weights move only the zeros the reference sees, not the closed-loop poles:

    u[k] = K_P e_p[k] + K_I T_s Σ e + K_D d[k]

The memory of one PID is three floats in a caller-owned array, so the fast kernel can keep
every loop's state in one contiguous block.
"""

from __future__ import annotations

from numba import njit

# Layout of one PID's memory.
PID_INTEGRAL, PID_DERIV, PID_PREV_ED = 0, 1, 2
PID_SIZE = 3


@njit(cache=True)
def pid_update(
    mem,
    off: int,
    ref: float,
    meas: float,
    kp: float,
    ki: float,
    kd: float,
    mu: float,
    spw: float,
    spp: float,
    imax: float,
    out_max: float,
    ts: float,
    extra: float,
) -> float:
    """Advance one PID by a sample; returns the output limited to ±``out_max``.

    ``mem[off:off+3]`` holds integral, filtered derivative and the previous derivative
    input. ``extra`` is added before the output limit (excitation at the controller
    output, Figure 5.3) so that the anti-windup sees what is actually commanded. ``spw``
    and ``spp`` are the set-point weights c and b of the derivative and the proportional.
    """
    e = ref - meas
    e_p = spp * ref - meas
    e_d = spw * ref - meas
    denom = kd * mu + ts
    if denom > 0.0:
        d = (kd * mu * mem[off + PID_DERIV] + (e_d - mem[off + PID_PREV_ED])) / denom
    else:
        d = 0.0
    mem[off + PID_DERIV] = d
    mem[off + PID_PREV_ED] = e_d

    integral = mem[off + PID_INTEGRAL]
    u_unsat = kp * e_p + ki * integral + kd * d + extra
    # Conditional integration: do not integrate further into a saturated output.
    if ki > 0.0 and not ((u_unsat >= out_max and e > 0.0) or (u_unsat <= -out_max and e < 0.0)):
        integral += ts * e
        if ki * integral > imax:
            integral = imax / ki
        elif ki * integral < -imax:
            integral = -imax / ki
        mem[off + PID_INTEGRAL] = integral
    u = kp * e_p + ki * integral + kd * d + extra
    if u > out_max:
        u = out_max
    elif u < -out_max:
        u = -out_max
    return u


@njit(cache=True)
def pid_reset(mem, off: int, meas_ref_diff: float) -> None:
    """Forget the integral and derivative (on arming, or when a loop takes over)."""
    mem[off + PID_INTEGRAL] = 0.0
    mem[off + PID_DERIV] = 0.0
    mem[off + PID_PREV_ED] = meas_ref_diff
