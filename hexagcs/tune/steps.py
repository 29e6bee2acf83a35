"""The verification's flights and what they measure: the rate steps and doublets flown
with new gains, read from their datasets and predicted for the gains as the vehicle flies
them, so that the flight is judged like with like (hexagcs autotune and verify).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt

from hexagcs.autopilots import Profile
from hexagcs.campaigns.datasets import longest_unrecorded_s
from hexagcs.campaigns.mission import Mission, parse_mission
from hexagcs.errors import NotVerifiedError
from hexagcs.tune.advice import OVERSHOOT_GAP_PTS, RISE_SHARE, design_response
from hexagcs.tune.analysis import step_metrics
from hexagcs.tune.pipeline import AxisTune, step_summary

STEP_DEG_S = 20.0  # verification rate step, as the thesis's simulation test (Figure 6.3)
STEP_S = 1.5
DOUBLET_PULSE_S = 0.5  # verification rate doublet: +20°/s, −20°/s, half a second each
#: A rate step's rise and overshoot are read from the log only where it kept its records;
#: across a hole the dataset is a straight line. A hole in the transient longer than this
#: share of the rise measured hides the step's shape: the step is flown again.
STEP_GAP_SHARE = 0.25
#: Times a step whose transient the log dropped is flown again before it is reported as
#: it is, with a warning. (ArduCopter's SITL far faster than real time, and SD cards too
#: slow for what is logged, drop stretches of tens of milliseconds.)
STEP_REFLIGHTS = 2
#: A step whose rate's noise is over NOISE_SHARE of it is flown again larger, up to
#: STEP_MAX_DEG_S: a peak read on a noisy rate stands above the loop's own by about twice
#: the noise's RMS (PX4's SIH quad, whose simulated gyro has 8°/s of noise on roll: a
#: 23 % overshoot read 70 % at 20°/s).
NOISE_SHARE = 0.05
STEP_MAX_DEG_S = 60.0
#: A larger roll or pitch step is held shorter, so that the vehicle tilts no further than
#: this (the standard step of the slowest-held profile tilts the vehicle 12–30°).
STEP_TILT_DEG = 20.0
#: A flown step whose rate is noisier than this share of the step is measured, and its
#: prediction with it, through the same zero-phase low-pass (:func:`smoothing_hz`: about
#: three times the closed loop's bandwidth), so that the noise's peaks are not read
#: as overshoot.
SMOOTH_SHARE = 0.02


def step_rate_deg_s(noise_rad_s: float | None) -> float:
    """The verification's step (deg/s) for a rate of ``noise_rad_s`` RMS noise: at least
    :data:`STEP_DEG_S`, large enough for the noise to be :data:`NOISE_SHARE` of it, at most
    :data:`STEP_MAX_DEG_S`. None or a non-finite noise: the standard step."""
    if noise_rad_s is None or not math.isfinite(noise_rad_s) or noise_rad_s <= 0.0:
        return STEP_DEG_S
    wanted = math.degrees(noise_rad_s) / NOISE_SHARE
    return float(min(max(STEP_DEG_S, wanted), STEP_MAX_DEG_S))


def louder_step(step: dict[str, float]) -> float | None:
    """The step (deg/s) to fly again for a measured ``step`` whose rate's noise
    (``noise_pct`` of its ``step_deg_s``) is over :data:`NOISE_SHARE` of it
    (:func:`step_rate_deg_s`); None when the step is quiet enough, or cannot grow by a
    fifth at least."""
    noise, rate = step.get("noise_pct"), step.get("step_deg_s", STEP_DEG_S)
    if noise is None or not math.isfinite(noise) or noise <= 100.0 * NOISE_SHARE:
        return None
    bigger = step_rate_deg_s(math.radians(rate) * noise / 100.0)
    return bigger if bigger >= 1.2 * rate else None


def step_hold_s(
    profile: Profile, axis: str, rate_deg_s: float, base_s: float | None = None
) -> float:
    """How long the verification holds an ``axis`` step of ``rate_deg_s``: ``base_s``
    (default the profile's time; longer for a slow design, :func:`step_length_s`). A roll
    or pitch step is held no longer than tilts the vehicle by :data:`STEP_TILT_DEG`, or by
    what the profile's standard step tilts where that is more: a rate step held longer
    only leans the vehicle into its angle guard and flies it away sideways (a roll step
    held 10 s for a design with a slow tail drifted 83 m). Yaw is held as long as asked."""
    standard = profile.verify_step_s.get(axis, STEP_S)
    hold = standard if base_s is None else base_s
    if axis == "yaw":
        return hold
    return min(hold, max(STEP_TILT_DEG, STEP_DEG_S * standard) / rate_deg_s)


def smoothing_hz(tu: AxisTune) -> float | None:
    """The cut-off (Hz) a noisy verification step of ``tu``'s design is read through:
    1 / the design's 90 % rise, or 1 / its dominant pair's own rise where that is faster.
    A design whose step creeps its last tenth on a slow tail (a slow pole beside a zero
    of the plant) has a rise of seconds while its pair answers in a fraction of one; a
    cut-off from the creep would smooth the answer away. None without a design."""
    rise = tu.designed.get("rise_s", math.inf) if tu.designed else math.inf
    return smoothing_for(rise, tu.lam)


def smoothing_for(rise_s: float, lam: complex | None) -> float | None:
    """:func:`smoothing_hz` of a design whose step rises in ``rise_s`` (s) on the dominant
    pole ``lam``: 1 / the faster of that rise and the pair's own. None without either."""
    rises = []
    if 0.0 < rise_s < math.inf:
        rises.append(rise_s)
    if lam is not None and lam.real < 0.0:
        from scipy import signal as sps

        w0, zeta = abs(lam), -lam.real / abs(lam)
        t = np.linspace(0.0, 20.0 / w0, 2000)
        _, y = sps.step(sps.TransferFunction([w0 * w0], [1.0, 2.0 * zeta * w0, w0 * w0]), T=t)
        pair = step_metrics(t, y, 1.0).rise_s
        if 0.0 < pair < math.inf:
            rises.append(pair)
    return 1.0 / min(rises) if rises else None


def smoothed(t: np.ndarray, y: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """``y`` through a zero-phase second-order Butterworth low-pass at ``cutoff_hz``
    (forward and backward: no lag, so rise and peak stay where they are); ``y`` itself when
    the record is too short or the cut-off not below its Nyquist frequency."""
    y = np.asarray(y, dtype=float)
    if len(t) < 16:
        return y
    fs = 1.0 / float(t[1] - t[0])
    if not 0.0 < cutoff_hz < 0.45 * fs:
        return y
    b, a = butter(2, cutoff_hz, fs=fs)
    return filtfilt(b, a, y)


def rate_noise(t: np.ndarray, y: np.ndarray, cutoff_hz: float) -> float:
    """RMS of the rate ``y`` above ``cutoff_hz`` (what :func:`smoothed` takes out)."""
    return float(np.std(np.asarray(y, dtype=float) - smoothed(t, y, cutoff_hz)))


def verification_head(name: str, path: str, profile: Profile, altitude: float) -> list[str]:
    """The ``[mission]`` lines every verification flight shares (TOML lines)."""
    return [
        "[mission]",
        f'name = "{name}"',
        f'path = "{path}"',
        f"rate_hz = {profile.verify_rate_hz:g}",
        "angle_limit_deg = 25",
        "abort_angle_deg = 60",
        f"altitude_m = {altitude}",
        "settle_s = 2",
        "gap_s = 1.5",
        "seed = 7",
        "max_drift_m = 80",
    ]


#: A verification step lasts at least this many times its design's 90 % rise.
STEP_RISES = 3.0


def step_length_s(closed_loop: dict[str, list[float]] | None, base_s: float) -> float:
    """How long to hold a verification step of a design whose closed loop is
    ``closed_loop`` (``{"num", "den"}``, or None): ``base_s``, or :data:`STEP_RISES` times
    the design's 90 % rise where that is longer (a slow vehicle's design, whose step would
    otherwise end before it rose and measure nothing)."""
    if not closed_loop:
        return base_s
    from scipy import signal as sps

    try:
        sys_ = sps.TransferFunction(closed_loop["num"], closed_loop["den"])
        t = np.linspace(0.0, 20.0 * base_s, 4000)
        _, y = sps.step(sys_, T=t)
    except (ValueError, KeyError, np.linalg.LinAlgError):
        return base_s
    final = y[-1]
    if not (np.isfinite(final) and final > 0):
        return base_s
    above = np.nonzero(y >= 0.9 * final)[0]
    if above.size == 0:
        return base_s
    return float(max(base_s, STEP_RISES * t[above[0]]))


def verification_mission(
    axes: list[str],
    profile: Profile,
    altitude: float = 5.0,
    doublets: bool = True,
    rates: dict[str, float] | None = None,
    step_s: dict[str, float] | None = None,
) -> Mission:
    """A rate step and (unless not ``doublets``) a rate doublet on each axis, flown as the
    autopilot's ``profile`` can: hexa-sitl's System ID mode with the angle loop stepped
    aside (SID_RATE_ONLY), ArduCopter's sticks in ACRO. ``rates``: an axis's step (deg/s,
    :func:`step_rate_deg_s`; default :data:`STEP_DEG_S`); ``step_s``: the step's length per
    axis where it differs from the profile's (:func:`step_length_s`), either held as
    :func:`step_hold_s` says for the step's size."""
    rates = rates or {}
    step_s = step_s or {}
    parts = verification_head("verify", profile.verify_path, profile, altitude)
    parts += ["[mission.params]", *(f"{k} = {v:g}" for k, v in profile.verify_params.items())]
    for ax in axes:
        rate = rates.get(ax, STEP_DEG_S)
        parts += [
            "[[manoeuvre]]",
            f'name = "{ax}_step_up"',
            f'axis = "{ax}"',
            'input = "rate"',
            'signal = "step"',
            f"amplitude = {rate:g}",
            f"duration_s = {step_hold_s(profile, ax, rate, step_s.get(ax)):g}",
            'use = "validation"',
        ]
        if not doublets:
            continue
        parts += [
            "[[manoeuvre]]",
            f'name = "{ax}_doublet"',
            f'axis = "{ax}"',
            'input = "rate"',
            'signal = "doublet"',
            f"amplitude = {STEP_DEG_S}",
            f"pulse_s = {DOUBLET_PULSE_S}",
            'use = "validation"',
        ]
    return parse_mission("\n".join(parts) + "\n", Path("verify.toml"))


def step_from_dataset(
    path: Path,
    closed_loop: dict[str, list[float]] | None = None,
    amplitude: float | None = None,
    smooth_hz: float | None = None,
) -> dict[str, float]:
    """Rise time, overshoot and settling of a rate step from its dataset.

    As MATLAB's ``stepinfo`` with ``yinit``, the step is measured from the rate the vehicle
    had when its target started to move to the target's median over the step: a vehicle
    still turning at a few degrees a second when the stick moved would otherwise seem to
    rise slower (turning with the step) or faster (against it). ``peak_s`` is the time of
    the peak from the target's start.

    ``log_gap_s`` is the longest stretch without log records from just before the step
    to its peak (after the 90 % crossing): the part that rise and overshoot are read from.
    It is infinite when the record starts inside the step with the rate already past 10 %
    of it: the log dropped its start (a window snapped to the logged excitation then begins
    after the hole).
    """
    z = np.load(path)
    recorded = z["recorded"] if "recorded" in z.files else None
    return step_from_record(z["t"], z["y"], z["ref"], recorded, closed_loop, amplitude, smooth_hz)


def step_samples(ref: np.ndarray, amplitude: float | None = None) -> np.ndarray:
    """Indices of the step in a record of its target ``ref``: where |ref| is above half of
    its largest value, or, given the step's ``amplitude`` (rad/s, signed), the first run of
    samples where the target is beyond half of it in its direction. What the vehicle does
    after the step then stays out: ArduCopter's hover mode levels the tilt a held ACRO step
    leaves with a rate target of the other sign and several times the step (−70°/s after a
    20°/s pitch step), which a record that runs on past the step holds."""
    ref = np.asarray(ref, dtype=float)
    if amplitude is None or amplitude == 0.0:
        return np.flatnonzero(np.abs(ref) > 0.5 * np.max(np.abs(ref)))
    above = np.sign(amplitude) * ref > 0.5 * abs(amplitude)
    if not np.any(above):
        return np.zeros(0, dtype=int)
    first = int(np.argmax(above))
    after = np.flatnonzero(~above[first:])
    end = first + int(after[0]) if after.size else ref.size
    return np.arange(first, end)


#: A step's target rises to its half-way crossing through samples each nearer the step
#: than the one before by more than this share of the largest such rise: a slower drift
#: before the step is not part of it (PX4's ACRO target once crept up by 0.1°/s a sample
#: for 20 ms before it rose by 2.5°/s a sample to its 20°/s).
STEP_START_SHARE = 0.05


def step_start(ref: np.ndarray, half: int, final: float) -> int:
    """Where a step starts in its target ``ref``: the last sample before the target's
    crossing of half the step (index ``half``, towards ``final``) from which it rose to
    that crossing without a pause, each sample nearer ``final`` than the one before by
    more than :data:`STEP_START_SHARE` of the largest rise per sample on the way (0 when
    the record starts inside the step or inside that rise).

    The step is read from the set-point itself, from its own half-way threshold back to
    where its rise began: a clean step starts at the sample before its jump, a target
    slewed by the autopilot's acceleration limit (ArduCopter's ACRO) or lagged by its
    input shaping (an angle step) where it began to move, and a target that sat off zero
    before the step does not move the start to where it first left zero (ArduCopter's
    pitch target once sat at 1.7-1.9°/s for 55 ms before the stick's 20°/s, from the
    attitude correction; measured from there, the flight's rise read 2.5 times the
    prediction's, which has no such offset)."""
    ref = np.asarray(ref, dtype=float)
    if half <= 0:
        return 0
    toward = np.sign(final - ref[half - 1])
    a, fastest = half, 0.0
    while a > 0:
        rise = toward * (ref[a] - ref[a - 1])
        fastest = max(fastest, rise)
        if not rise > STEP_START_SHARE * fastest or rise <= 0.0:
            break
        a -= 1
    return a if a < half else half - 1


def step_from_record(
    t: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    recorded: np.ndarray | None = None,
    closed_loop: dict[str, list[float]] | None = None,
    amplitude: float | None = None,
    smooth_hz: float | None = None,
) -> dict[str, float]:
    """:func:`step_from_dataset` on arrays: the time ``t`` (s, uniform), the rate ``y`` and
    the rate loop's target ``ref`` (rad/s), ``recorded`` 1 where the log had its records
    (default everywhere), ``amplitude`` the step commanded (rad/s; the step is then the
    samples :func:`step_samples` finds for it). The verification's flown step and the step
    the tuner predicts for it (:func:`predicted_step`) are measured by this one function.
    ``smooth_hz``: the rate (and the design's response on the target) is read through
    :func:`smoothed` at that cut-off (a noisy rate, :data:`SMOOTH_SHARE`)."""
    noise = 0.0
    if smooth_hz:
        noise = rate_noise(t, y, smooth_hz)
        y = smoothed(t, y, smooth_hz)
    on = step_samples(ref, amplitude)
    if on.size < 5:
        return {}
    half, b = on[0], on[-1]
    final = float(np.median(ref[half : b + 1]))
    a = step_start(ref, half, final)
    y0 = float(y[a])
    size = final - y0
    if size == 0.0:
        return {}
    tt = t[a : b + 1] - t[a]
    yy = (y[a : b + 1] - y0) / size  # 0 at the start, 1 at the target
    out = step_summary(step_metrics(tt, yy, 1.0))
    recorded = np.ones(len(t)) if recorded is None else recorded
    crossed = np.flatnonzero(yy >= 0.9)
    peak = int(np.argmax(yy))
    out["peak_s"] = float(tt[peak])
    end = a + max(peak, int(crossed[0]) if crossed.size else len(yy) - 1)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out["log_gap_s"] = longest_unrecorded_s(recorded[max(a - 1, 0) : end + 2], dt)
    # (a record that starts inside the step, with the rate already moving beyond what its
    # noise moves it: three times its RMS)
    if half == 0 and abs(y[0]) >= 0.1 * abs(final) + 3.0 * noise:
        out["log_gap_s"] = math.inf
    if closed_loop:
        # Like with like: the design flown on the target the vehicle's rate loop was
        # given (ArduCopter shapes the stick's step and adds its angle loop's correction),
        # measured the same way as the flight.
        pred = design_response(closed_loop, t, ref, start=y0)
        if smooth_hz:
            pred = smoothed(t, pred, smooth_hz)
        p = step_summary(step_metrics(tt, (pred[a : b + 1] - y0) / size, 1.0))
        out["designed_on_target_rise_s"] = p["rise_s"]
        out["designed_on_target_overshoot_pct"] = p["overshoot_pct"]
    return out


def measure_step(
    path: Path,
    design: dict[str, list[float]] | None,
    rate_deg_s: float,
    cutoff_hz: float | None,
) -> dict[str, float]:
    """A verification step from its dataset (:func:`step_from_dataset`), read through the
    zero-phase low-pass at ``cutoff_hz`` when its rate's noise above that is over
    :data:`SMOOTH_SHARE` of the step (``noise_pct`` above ``noise_cutoff_hz``; ``smoothed_hz``
    when it was read through the low-pass). ``step_deg_s``: the step flown."""
    rate = math.radians(rate_deg_s)
    z = np.load(path)  # read once: measured raw, and again through the low-pass
    rec = (z["t"], z["y"], z["ref"], z["recorded"] if "recorded" in z.files else None)
    step = step_from_record(*rec, design, rate)
    step["step_deg_s"] = rate_deg_s
    if not cutoff_hz or not step:
        return step
    noise = rate_noise(z["t"], z["y"], cutoff_hz) / rate
    step["noise_pct"] = 100.0 * noise
    step["noise_cutoff_hz"] = cutoff_hz
    if noise > SMOOTH_SHARE:
        step.update(step_from_record(*rec, design, rate, smooth_hz=cutoff_hz))
        step["smoothed_hz"] = cutoff_hz
    return step


def predicted_step(
    tu: AxisTune,
    profile: Profile,
    params: dict[str, float],
    rate_deg_s: float = STEP_DEG_S,
    smooth_hz: float | None = None,
) -> dict[str, float]:
    """The verification's rate step on ``tu``'s axis as the tuner predicts it: the gains'
    discrete controller (``tu.controller``) against the identified model, driven as the
    vehicle's verification drives its rate loop (the profile's
    :meth:`~hexagcs.autopilots.base.LoopModel.verification_step`; ``params``: the vehicle's
    parameters with the new ones), measured by :func:`step_from_record` as the flight is
    (``rate_deg_s``: the step flown; ``smooth_hz``: the flight's smoothing). Empty without a
    controller or a model.

    Where the poles were placed on a reduction of the identified model
    (``tu.reduction``), the step is predicted on the reduction too. The two agree over the
    band the reduction was fitted on; where their steps differ by more than the
    design-against-flight goals (:data:`~hexagcs.tune.advice.OVERSHOOT_GAP_PTS`,
    :data:`~hexagcs.tune.advice.RISE_SHARE`) and the identified model's step is wild
    (:func:`wild_on_model`), that step is made by the slow poles and zeros outside the
    band, which the reduction left out because no PID places them and which a campaign's
    few slow cycles barely fix (thesis_sim's yaw fd(3,1) has an unstable pole at
    0.21 rad/s that the simulator's plant does not: a design on its reduction was
    predicted on it at 149 % and flew 8.7 %). The prediction then comes from the model the
    gains were designed on, and a warning in ``tu.warnings`` says so with both figures.
    Where both steps are calm the identified model's stands, slow poles and all: on
    thesis_sim's roll fd(3,1) predicts 12.7-13 %, its reduction 20 %, and the vehicle,
    whose slow unstable pair fd(3,1) only partly keeps, flew 15-21 % (docs/tuning.md)."""
    on_model = _predicted_on(tu.plant, tu, profile, params, rate_deg_s, smooth_hz)
    red = (tu.reduction or {}).get("plant")
    if not on_model or not red:
        return on_model
    on_red = _predicted_on(red, tu, profile, params, rate_deg_s, smooth_hz)
    if not on_red or steps_agree(on_model, on_red) or not wild_on_model(on_model, on_red):
        return on_model
    tu.warnings = [w for w in tu.warnings if not w.startswith(PREDICTED_ON_REDUCTION)]
    tu.warnings.append(
        f"{PREDICTED_ON_REDUCTION} ({on_red['overshoot_pct']:.1f} %, "
        f"{on_red['rise_s'] * 1000:.0f} ms): on {tu.model or 'the identified model'} itself the "
        f"{rate_deg_s:g}°/s step flies {on_model['overshoot_pct']:.1f} % in "
        f"{on_model['rise_s'] * 1000:.0f} ms, made by its slow poles and zeros outside the "
        "band both share, which the design left out; if the verification follows the "
        "identified model instead, fly a campaign with longer slow sweeps"
    )
    return on_red


#: How the warning of a prediction made on the reduction begins (one per axis).
PREDICTED_ON_REDUCTION = "the verification's step is predicted on the reduction designed on"


def steps_agree(a: dict[str, float], b: dict[str, float]) -> bool:
    """Whether two predicted steps agree within the design-against-flight goals: overshoot
    within :data:`~hexagcs.tune.advice.OVERSHOOT_GAP_PTS` points and rise within
    :data:`~hexagcs.tune.advice.RISE_SHARE` of ``b``'s; a step that did not rise or whose
    figures are not finite agrees with none."""
    os_a, os_b = a.get("overshoot_pct", math.nan), b.get("overshoot_pct", math.nan)
    rise_a, rise_b = a.get("rise_s", math.nan), b.get("rise_s", math.nan)
    if not all(math.isfinite(x) for x in (os_a, os_b, rise_a, rise_b)) or not rise_b > 0:
        return False
    return abs(os_a - os_b) <= OVERSHOOT_GAP_PTS and abs(rise_a / rise_b - 1.0) <= RISE_SHARE


def wild_on_model(on_model: dict[str, float], on_red: dict[str, float]) -> bool:
    """Whether the identified model's predicted step overshoots more than
    :data:`~hexagcs.tune.pipeline.DESIGNED_OS_MAX` (or does not settle to a figure) where
    the reduction's stays within it: beyond it the step is one the −mα rule does not
    describe, made by poles the design did not place."""
    from hexagcs.tune.pipeline import DESIGNED_OS_MAX

    os_model = on_model.get("overshoot_pct", math.nan)
    os_red = on_red.get("overshoot_pct", math.nan)
    return not os_model <= DESIGNED_OS_MAX and os_red <= DESIGNED_OS_MAX


def _predicted_on(
    plant: dict,
    tu: AxisTune,
    profile: Profile,
    params: dict[str, float],
    rate_deg_s: float,
    smooth_hz: float | None,
) -> dict[str, float]:
    """:func:`predicted_step`'s step on ``plant`` (a plant's dict form)."""
    from hexagcs.continuous import as_continuous

    model = profile.loop_model()
    if tu.controller is None or not plant or model is None:
        return {}
    rec = model.verification_step(
        as_continuous(plant),
        tu.controller,
        params,
        tu.axis,
        math.radians(rate_deg_s),
        step_hold_s(
            profile,
            tu.axis,
            rate_deg_s,
            step_length_s(tu.closed_loop, profile.verify_step_s.get(tu.axis, STEP_S)),
        ),
    )
    out = step_from_record(
        rec["t"], rec["y"], rec["ref"], amplitude=math.radians(rate_deg_s), smooth_hz=smooth_hz
    )
    out.pop("log_gap_s", None)
    return out


class VerificationError(NotVerifiedError):
    """The verification flights measured nothing for an axis: its gains are not verified."""


def step_measured(step: dict[str, float]) -> bool:
    """True when a verification step gave a rise and an overshoot (finite numbers): a step
    with no dataset, or one whose logged rate never crossed 90 % of its target, measured
    nothing, and has not verified the gains."""
    return all(
        isinstance(step.get(k), float | int) and math.isfinite(step[k])
        for k in ("rise_s", "overshoot_pct")
    )


def step_hidden_by_log_gap(step: dict[str, float]) -> bool:
    """True when the log dropped more of a measured step's transient than
    :data:`STEP_GAP_SHARE` of its time scale (its rise, or for a step that never reached
    90 % the time to its peak): its rise and overshoot are not what was flown."""
    gap = step.get("log_gap_s", 0.0)
    scale = min(step.get("rise_s", math.inf), step.get("peak_s", math.inf))
    return gap == math.inf or (gap > 0.0 and not gap <= STEP_GAP_SHARE * scale)


def doublet_from_dataset(
    path: Path, closed_loop: dict[str, list[float]] | None = None
) -> dict[str, float]:
    """How a flown rate doublet followed its reference, and how well the design foretold it.

    ``peak_ratio`` is the largest measured rate over the doublet's amplitude (the reversal
    is a step of twice the amplitude: an overshooting loop peaks above 1). With the designed
    closed loop Gc(s) of (6.3) (``{"num", "den"}``), ``design_fit_pct`` is the fit (MATLAB's
    compare formula) of its response to the same reference, held between samples, to the
    measured rate: near 100 the loop flies as designed, far below it the model or the design
    is wrong. (The fit of the rate to the reference itself says little: a well-tuned loop
    lags a half-second pulse enough to score below zero.)
    """
    from hexagcs.ident.validate import fit_percent

    z = np.load(path)
    t, y, ref = z["t"], z["y"], z["ref"]
    amp = float(np.max(np.abs(ref)))
    if t.size < 10 or amp == 0.0:
        return {}
    out = {"peak_ratio": float(np.max(np.abs(y)) / amp)}
    if closed_loop:
        out["design_fit_pct"] = fit_percent(y, design_response(closed_loop, t, ref))
    return out
