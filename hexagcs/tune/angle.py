"""The angle loop around a closed rate loop: its P gain, margins, step and rate limits.

The cascade of (4.6)–(4.9): the outer loop turns the angle error into a rate target,
r = P·(φ_t − φ) (4.6)/(4.8), the closed rate loop T makes the body rate follow it, and the
attitude estimate integrates the rate (p ≈ φ̇, §4.3). Seen from the angle loop the plant is
T(z)·I(z), with I the estimator's integration at the loop rate, so the open angle loop is

    L(z) = P · T(z) · I(z),   I(z) = Ts / (1 − z⁻¹).

ArduCopter (``ATC_ANG_RLL_P/PIT_P/YAW_P``) and PX4 (``MC_ROLL_P/MC_PITCH_P/MC_YAW_P``) run
the same P, optionally behind input shaping: the command is smoothed with a time constant
(ArduCopter ``ATC_INPUT_TC``) and the smoothed command's rate is fed forward into the rate
target. With shaping S(z) (a first-order lag of time constant τ) and feed-forward D(z) =
(1 − z⁻¹)/Ts the angle follows its command as

    φ/φ_c = S · T · (P·I + f) / (1 + P·I·T),   r/φ_c = S · (P + f·D) / (1 + P·I·T),

f = 1 with feed-forward, 0 without (I·D = 1). Everything is built at the loop rate: a
continuous closed rate loop is discretised exactly with its delay (zero-order hold, the
rate target is held for a period), so the angle P is designed for the sampled cascade.

The rule
--------
The angle P is the largest gain within the parameter's range for which

* the predicted angle-step overshoot is at most ``overshoot_max_pct``,
* the angle loop's phase and gain margins pass the thresholds the rate loop is checked
  against (:class:`hexagcs.tune.checks.Thresholds`: 30°, 6 dB), read with the exact delay
  as :func:`hexagcs.tune.margins.margins_from_response` reads the rate loop's.

For a first-order closed rate loop T = ω_b/(s + ω_b) this is the classic placement of the
outer loop below the inner one: φ/φ_c = Pω_b/(s² + ω_b s + Pω_b), damping ζ = ½√(ω_b/P), so
an overshoot limit fixes ζ (5 %: ζ = 0.69) and P = ω_b/(4ζ²) ≈ 0.52 ω_b, a crossover near
ω_b/2. Delay and the rate loop's own resonance lower the gain further; the design reads
them from the model instead of a fixed factor. Table 4.1's angle gains (P_φ = P_θ = 4 1/s)
were found empirically; :func:`design_angle_loop` checks them the same way.

The step needs a rate target of up to ``rate_per_rad`` × the step (the jump P·Δφ without
shaping): a rate limit (hexa-sitl ``ATC_RATE_MAX``, PX4 ``MC_ROLLRATE_MAX`` …) below it
turns the step into a ramp, and the design no longer holds. Its largest change per period
is the angular acceleration the target asks for (ArduCopter ``ATC_ACCEL_*_MAX``, whose
sensible values :mod:`hexagcs.tune.shaping` derives from the plant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.signal

from hexagcs.ident.d2c import c2d_zoh
from hexagcs.tune.analysis import StepMetrics, step_metrics
from hexagcs.tune.checks import Thresholds
from hexagcs.tune.margins import Margins, margins_from_response

__all__ = [
    "AngleDesign",
    "AngleLoopForm",
    "angle_loops",
    "angle_margins",
    "angle_step",
    "design_angle_loop",
    "discrete_rate_loop",
    "evaluate_angle_gain",
    "output_per_rad",
]

#: Overshoot the design allows by default (%): one point below the 5 % goal for what the
#: linear model does not see (noise, the estimator's accelerometer correction).
OVERSHOOT_MAX_PCT = 4.0

#: Gains tried on a log grid over the parameter's range before the bisection.
SEARCH_POINTS = 25


@dataclass(frozen=True)
class AngleLoopForm:
    """How an autopilot runs its angle loop around the rate loop.

    Attributes
    ----------
    rate_hz : float
        Loop rate of the angle controller, Hz (the rate loop's, for the autopilots here).
    rate_max : float
        Limit of the rate target, rad/s (inf: none).
    input_tc : float
        Time constant of the command's first-order shaping, s (0: none).
    feedforward : bool
        Whether the shaped command's rate is added to the rate target.
    p_min, p_max : float
        Range of the angle P parameter, 1/s.
    """

    rate_hz: float
    rate_max: float = math.inf
    input_tc: float = 0.0
    feedforward: bool = False
    p_min: float = 0.0
    p_max: float = 50.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"loop rate must be a positive number of Hz, got {self.rate_hz}")
        if not self.rate_max > 0:
            raise ValueError(f"rate limit must be positive, got {self.rate_max}")
        if not (math.isfinite(self.input_tc) and self.input_tc >= 0):
            raise ValueError(f"input time constant must be ≥ 0 s, got {self.input_tc}")
        if not (0.0 <= self.p_min < self.p_max < math.inf):
            raise ValueError(f"angle P range must be 0 ≤ min < max, got {self.p_min}…{self.p_max}")

    @property
    def ts(self) -> float:
        """The loop period, s."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class AngleDesign:
    """An angle P and what it gives.

    Attributes
    ----------
    p : float
        Angle gain, 1/s (rate target per angle error).
    crossover : float
        Where |L| crosses 1, rad/s (the angle loop's bandwidth, roughly).
    rate_bandwidth : float
        −3 dB frequency of the closed rate loop, rad/s.
    margins : Margins
        Of the angle loop L.
    step : StepMetrics
        Predicted response to an angle-command step.
    rate_per_rad : float
        Largest |rate target| per radian of angle step, rad/s per rad.
    accel_per_rad : float
        Largest change of the rate target per period / Ts, per radian of step (rad/s²/rad).
    bound : str
        What stopped the gain: ``"overshoot"``, ``"margins"``, ``"max"`` (the parameter's
        range) or ``""`` (only evaluated, not designed).
    """

    p: float
    crossover: float
    rate_bandwidth: float
    margins: Margins
    step: StepMetrics
    rate_per_rad: float
    accel_per_rad: float
    bound: str = ""

    def rate_needed(self, step_rad: float) -> float:
        """The rate limit (rad/s) an angle step of ``step_rad`` needs to fly as designed."""
        return self.rate_per_rad * abs(step_rad)

    def accel_needed(self, step_rad: float) -> float:
        """The rate-target acceleration (rad/s²) an angle step of ``step_rad`` asks for."""
        return self.accel_per_rad * abs(step_rad)


def _siso(sys: control.LTI) -> control.TransferFunction:
    tf = control.tf(sys)
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise ValueError(f"the closed rate loop must be SISO, got {tf.ninputs}×{tf.noutputs}")
    return tf


def discrete_rate_loop(
    rate_loop: control.LTI, ts: float, delay: float = 0.0
) -> control.TransferFunction:
    """The closed rate loop at the loop period ``ts``, delay included.

    A continuous model (``dt`` 0) is discretised with a zero-order hold and its delay
    exactly, also a fractional one (:func:`hexagcs.ident.d2c.c2d_zoh`). A discrete model must
    run at ``ts``; its delay must then be whole periods (z⁻ⁿ); another delay is refused.
    """
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay must be ≥ 0 s, got {delay}")
    tf = _siso(rate_loop)
    num = np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError("the closed rate loop has non-finite coefficients")
    if control.isctime(tf, strict=True):
        b, f = c2d_zoh(num, den, delay, ts)
        n = max(b.size, f.size)  # powers of z⁻¹ → of z
        return control.tf(np.pad(b, (0, n - b.size)), np.pad(f, (0, n - f.size)), ts)
    if tf.dt is True or not math.isclose(float(tf.dt), ts, rel_tol=1e-6):
        raise ValueError(f"a discrete rate loop must run at the loop period {ts:g} s, got {tf.dt}")
    lag = delay / ts
    if abs(lag - round(lag)) > 1e-6:
        raise ValueError(f"a discrete rate loop's delay must be whole periods, got {lag:g}")
    return control.tf(num, np.concatenate((den, np.zeros(round(lag)))), ts)


def _poly(sys: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    num = np.atleast_1d(np.squeeze(sys.num[0][0])).astype(float)
    return num, np.atleast_1d(np.squeeze(sys.den[0][0])).astype(float)


def _operators(form: AngleLoopForm):
    """I, S and D of the module docstring as (num, den) in powers of z."""
    ts = form.ts
    alpha = 1.0 if form.input_tc <= 0 else ts / (ts + form.input_tc)
    integ = (np.array([ts, 0.0]), np.array([1.0, -1.0]))  # Ts/(1 − z⁻¹)
    shape = (np.array([alpha, 0.0]), np.array([1.0, -(1.0 - alpha)]))  # the input lag
    deriv = (np.array([1.0, -1.0]), np.array([ts, 0.0]))  # (1 − z⁻¹)/Ts
    return integ, shape, deriv


def angle_loops(p: float, t_rate: control.TransferFunction, form: AngleLoopForm):
    """Open loop L, command → angle and command → rate target, as discrete transfer
    functions (formulas in the module docstring); ``t_rate`` from :func:`discrete_rate_loop`.

    The closed loops are formed on polynomials, so that the rate loop's and the
    integrator's poles cancel exactly: the closed rate loop may have unstable poles that
    only the angle loop makes stable.
    """
    (ni, di), (ns, ds), (nd, dd) = _operators(form)
    nt, dt = _poly(t_rate)
    f = 1.0 if form.feedforward else 0.0
    pm = np.polymul
    char = np.polyadd(pm(di, dt), p * pm(ni, nt))  # (1 + P·I·T)·dI·dT
    ts = form.ts
    open_loop = control.tf(p * pm(ni, nt), pm(di, dt), ts)
    angle = _cancel_at_one(pm(pm(ns, nt), np.polyadd(p * ni, f * di)), pm(ds, char), ts)
    rate_num = pm(pm(ns, np.polyadd(p * dd, f * nd)), pm(di, dt))
    rate_target = _cancel_at_one(rate_num, pm(pm(ds, dd), char), ts)
    return open_loop, angle, rate_target


def _cancel_at_one(num: np.ndarray, den: np.ndarray, ts: float) -> control.TransferFunction:
    """num/den with common factors (z − 1) divided out.

    A rate loop whose plant has a zero at s = 0 has one at z = 1, which meets the
    integrator's pole there: both polynomials of the closed loop then vanish at z = 1, and
    the root left in the denominator is no pole of the loop.
    """
    one = np.array([1.0, -1.0])
    while num.size > 1 and den.size > 1:
        if abs(np.polyval(num, 1.0)) > 1e-9 * np.sum(np.abs(num)):
            break
        if abs(np.polyval(den, 1.0)) > 1e-9 * np.sum(np.abs(den)):
            break
        num, den = np.polydiv(num, one)[0], np.polydiv(den, one)[0]
    return control.tf(num, den, ts)


def _grid(t_rate: control.TransferFunction, ts: float, points: int = 800) -> np.ndarray:
    """ω from far below the slowest dynamics up to just under the Nyquist frequency."""
    z = np.asarray(control.poles(t_rate), dtype=complex)
    z = z[np.abs(z) > 1e-12]  # the delay's poles at z = 0 have no frequency
    mags = np.abs(np.log(z) / ts)
    mags = mags[np.isfinite(mags) & (mags > 0)]
    lo = max(float(np.min(mags)) * 1e-3 if mags.size else 1e-2, 1e-4)
    return np.geomspace(lo, 0.999 * math.pi / ts, points)


def angle_margins(p: float, t_rate: control.TransferFunction, form: AngleLoopForm) -> Margins:
    """Margins of L = P·T·I at the angle gain ``p``, read from its frequency response."""
    omega = _grid(t_rate, form.ts)
    zi = np.exp(-1j * omega * form.ts)
    resp = p * _freq(t_rate, omega) * form.ts / (1.0 - zi)  # P·T·I
    return margins_from_response(resp, omega)


def _freq(sys: control.TransferFunction, omega: np.ndarray) -> np.ndarray:
    return np.asarray(sys(np.exp(1j * omega * sys.dt)), dtype=complex).reshape(-1)


def _bandwidth(t_rate: control.TransferFunction, ts: float) -> float:
    """Where |T| falls below −3 dB after first reaching it (nan if it never does).

    Read against 1, not against the lowest frequency: a rate loop whose plant has a zero
    at s = 0 (the restoring moment of blade flapping) has no gain at DC but still follows
    its target across the band that matters.
    """
    omega = _grid(t_rate, ts)
    mag = np.abs(_freq(t_rate, omega))
    level = 1.0 / math.sqrt(2.0)
    reached = np.flatnonzero(mag >= level)
    if not reached.size:
        return math.nan
    below = np.flatnonzero(mag[reached[0] :] < level)
    return float(omega[reached[0] + below[0]]) if below.size else math.nan


def _stable(sys: control.TransferFunction) -> bool:
    return bool(np.all(np.abs(control.poles(sys)) < 1.0 - 1e-9))


def _step(sys: control.TransferFunction, n: int) -> np.ndarray:
    """First ``n`` samples of the unit step response of a discrete transfer function."""
    num = np.atleast_1d(np.squeeze(sys.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(sys.den[0][0])).astype(float)
    num = np.concatenate((np.zeros(den.size - num.size), num))  # powers of z⁻¹, proper
    return scipy.signal.lfilter(num / den[0], den / den[0], np.ones(n))


def _horizon(wc: float, form: AngleLoopForm) -> float:
    """60/ω_c (at least 2 s) plus five shaping time constants."""
    return max(60.0 / wc if math.isfinite(wc) and wc > 0 else 0.0, 2.0) + 5.0 * form.input_tc


def angle_step(
    p: float, t_rate: control.TransferFunction, form: AngleLoopForm, duration: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle and rate target after a unit angle-command step at t = 0 (limits inactive).

    ``duration`` defaults to 60/ω_c (at least 2 s), long
    enough for the overshoot and rise of any loop that passes the margins.
    Returns ``(t, angle, rate_target)``.
    """
    _, angle, rate_target = angle_loops(p, t_rate, form)
    if duration is None:
        duration = _horizon(angle_margins(p, t_rate, form).w_gain_cross, form)
    t = np.arange(int(math.ceil(duration / form.ts)) + 1) * form.ts
    return t, _step(angle, t.size), _step(rate_target, t.size)


def evaluate_angle_gain(
    p: float, t_rate: control.TransferFunction, form: AngleLoopForm, bound: str = ""
) -> AngleDesign:
    """What the angle gain ``p`` gives with the discrete closed rate loop ``t_rate``."""
    if not (math.isfinite(p) and p > 0):
        raise ValueError(f"angle P must be positive, got {p}")
    mg = angle_margins(p, t_rate, form)
    _, angle, _ = angle_loops(p, t_rate, form)
    if _stable(angle):
        t, y, r = angle_step(p, t_rate, form, _horizon(mg.w_gain_cross, form))
        step = step_metrics(t, y, 1.0)
        rate_per_rad = float(np.max(np.abs(r)))
        accel_per_rad = float(np.max(np.abs(np.diff(np.concatenate(([0.0], r)))))) / form.ts
    else:
        step = StepMetrics(math.inf, math.inf, math.inf, 1.0)
        rate_per_rad = accel_per_rad = math.inf
    return AngleDesign(
        p=float(p),
        crossover=mg.w_gain_cross,
        rate_bandwidth=_bandwidth(t_rate, form.ts),
        margins=mg,
        step=step,
        rate_per_rad=rate_per_rad,
        accel_per_rad=accel_per_rad,
        bound=bound,
    )


def output_per_rad(
    p: float,
    t_rate: control.TransferFunction,
    form: AngleLoopForm,
    rate_output: control.LTI,
    duration: float | None = None,
) -> float:
    """Largest |rate-controller output| per radian of angle step at the angle gain ``p``.

    ``rate_output`` is the closed rate loop from rate target to the controller's output,
    C_r/(1 + C_y·G), discrete at the loop rate. The linear design holds for a step while
    this times the step stays inside the output limit (hexa-sitl ``ATC_OUT_MAX``): a D on
    the error turns the rate target's jump P·Δφ into a kick of KD·P·Δφ/(Tf + Ts).
    """
    u_tf = _siso(rate_output)
    if not math.isclose(float(u_tf.dt or 0.0), form.ts, rel_tol=1e-6):
        raise ValueError(f"the rate loop's output model must run at {form.ts:g} s, got {u_tf.dt}")
    _, _, rate_target = angle_loops(p, t_rate, form)
    if duration is None:
        duration = _horizon(angle_margins(p, t_rate, form).w_gain_cross, form)
    nr, dr = _poly(rate_target)
    nu, du = _poly(u_tf)
    both = control.tf(np.polymul(nr, nu), np.polymul(dr, du), form.ts)
    u = _step(both, int(math.ceil(duration / form.ts)) + 1)
    return float(np.max(np.abs(u)))


def _why_not(d: AngleDesign, overshoot_max_pct: float, th: Thresholds) -> str:
    """``""`` when the evaluated gain meets the rule, else what it breaks."""
    if not math.isfinite(d.step.overshoot_pct) or d.margins.pm_deg < th.pm_min_deg:
        return "margins"
    if d.margins.gm_db < th.gm_min_db:
        return "margins"
    if d.step.overshoot_pct > overshoot_max_pct:
        return "overshoot"
    return ""


def design_angle_loop(
    rate_loop: control.LTI,
    form: AngleLoopForm,
    delay: float = 0.0,
    overshoot_max_pct: float = OVERSHOOT_MAX_PCT,
    thresholds: Thresholds | None = None,
    rtol: float = 2e-3,
) -> AngleDesign:
    """The largest angle P within ``form``'s range that meets the rule of the module docstring.

    Parameters
    ----------
    rate_loop
        The closed rate loop from rate target to measured rate (python-control transfer
        function or state space; continuous, or discrete at ``form``'s loop rate).
    form
        The autopilot's angle loop.
    delay
        The rate loop's transport delay, s (python-control models carry none).
    overshoot_max_pct
        Largest predicted angle-step overshoot, %.
    thresholds
        Margin limits (default: the rate loop's).
    rtol
        Relative resolution of the gain search.

    Raises
    ------
    ValueError
        When no gain of the range meets the rule (a closed rate loop that cannot carry an
        angle loop: too unstable for a P, or without gain at low frequency).
    """
    th = thresholds or Thresholds()
    t_rate = discrete_rate_loop(rate_loop, form.ts, delay)
    # The closed rate loop need not be stable by itself (on hexa-sitl the translational
    # coupling of blade flapping leaves a slow unstable pair the angle loop must catch), so
    # small gains may fail as well as large ones: a coarse log grid over the range finds
    # the largest gain that meets the rule, bisection then refines it towards the next.
    lo = max(form.p_min, 1e-3 * form.p_max)
    grid = np.geomspace(lo, form.p_max, SEARCH_POINTS)
    best, why = -1, ""
    for k in range(grid.size - 1, -1, -1):
        reason = _why_not(evaluate_angle_gain(grid[k], t_rate, form), overshoot_max_pct, th)
        if not reason:
            best = k
            break
        why = reason
    if best < 0:
        raise ValueError(
            f"no angle P in {lo:g}…{form.p_max:g} 1/s meets the rule (last: {why}): "
            "the closed rate loop cannot carry an angle loop; tune the rate loop first"
        )
    if best == grid.size - 1:
        return evaluate_angle_gain(form.p_max, t_rate, form, "max")
    lo, hi = float(grid[best]), float(grid[best + 1])
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        reason = _why_not(evaluate_angle_gain(mid, t_rate, form), overshoot_max_pct, th)
        if reason:
            hi, why = mid, reason
        else:
            lo = mid
    return evaluate_angle_gain(lo, t_rate, form, why)
