"""Excitation signals for identification (thesis §5.2) and the onboard System ID settings.

Generators are plain functions of time arrays so the ground station can use the same
signals for its pilot path. The onboard excitation (SYSTEMID mode) is configured by SID_*
parameters named like ArduPilot's System ID mode.

SID_AXIS selects where the signal enters (Figures 5.2 and 5.3):
1 roll angle, 2 pitch angle, 3 yaw rate (as the thesis's yaw experiment, Table 5.1),
7 roll rate, 8 pitch rate, 9 yaw rate, 10 roll, 11 pitch and 12 yaw controller output
(mixer input), 13 throttle.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.params import Param, declare

AXIS_NONE = 0
ANGLE_AXES = {1: 0, 2: 1}  # SID_AXIS → roll/pitch angle reference
RATE_AXES = {3: 2, 7: 0, 8: 1, 9: 2}  # → rate reference of roll/pitch/yaw
MIXER_AXES = {10: 0, 11: 1, 12: 2, 13: 3}  # → Up, Uq, Ur, Uw
VALID_AXES = (1, 2, 3, 7, 8, 9, 10, 11, 12, 13)

SIG_CHIRP, SIG_DOUBLET, SIG_STEP, SIG_MULTISINE = 0, 1, 2, 3

PARAMS = declare(
    Param(
        "SID_AXIS",
        0,
        0,
        13,
        "",
        "excitation input: 0 none, 1 roll angle, 2 pitch angle, "
        "3 yaw rate, 7–9 roll/pitch/yaw rate, 10–12 roll/pitch/yaw output, 13 throttle",
        integer=True,
    ),
    Param(
        "SID_SIGNAL",
        0,
        0,
        3,
        "",
        "0 exponential chirp, 1 two-sided doublet, 2 step, 3 multisine",
        integer=True,
    ),
    Param(
        "SID_MAGNITUDE",
        15.0,
        0.0,
        100.0,
        "deg|deg/s|%",
        "amplitude: deg for angles, deg/s for rates, % for outputs",
    ),
    Param("SID_F_START_HZ", 0.1, 0.01, 20.0, "Hz", "chirp start frequency"),
    Param("SID_F_STOP_HZ", 5.0, 0.02, 30.0, "Hz", "chirp stop frequency"),
    Param("SID_T_REC", 300.0, 0.5, 3600.0, "s", "length of the excitation"),
    Param("SID_T_FADE_IN", 0.0, 0.0, 60.0, "s", "cosine fade-in time"),
    Param("SID_T_FADE_OUT", 0.0, 0.0, 60.0, "s", "cosine fade-out time"),
    Param(
        "SID_NOISE_HZ",
        1.0,
        0.05,
        30.0,
        "Hz",
        "corner frequency of the excitation noise (second-order low-pass)",
    ),
    Param(
        "SID_NOISE",
        0.1,
        0.0,
        1.0,
        "",
        "Gaussian noise, standard deviation as a fraction of the amplitude (§5.3.1)",
    ),
    Param(
        "SID_POSHOLD",
        1,
        0,
        1,
        "",
        "hold the horizontal position with a slow loop while "
        "the excitation runs (beyond ArduPilot), so long sweeps stay near the start",
        integer=True,
    ),
    Param(
        "SID_POS_SCALE",
        0.3,
        0.05,
        1.0,
        "",
        "gain scale of that position loop: low keeps it well below the excited band",
    ),
    Param(
        "SID_RATE_ONLY",
        0,
        0,
        1,
        "",
        "with a roll or pitch rate input (SID_AXIS 7, 8): 1 "
        "switches that axis's angle loop off while the excitation runs, for rate-loop "
        "step tests",
        integer=True,
    ),
    Param("SID_DBL_T", 1.0, 0.05, 30.0, "s", "doublet pulse width"),
    Param(
        "SID_ANG_ERR",
        12.0,
        0.0,
        90.0,
        "deg",
        "stop the excitation when the roll or pitch angle strays this far from its command, "
        "averaged over a second (0: never); a sweep that saturates the rate loop can lose the "
        "mean attitude, and the vehicle then runs away (the thesis sweeps that complete stay "
        "within 8°)",
    ),
)

#: Time constant (s) of the average the SID_ANG_ERR guard compares: long against the
#: excited band's periods, short against a runaway.
ANG_ERR_TAU_S = 1.0


def chirp(t: np.ndarray, f_start: float, f_stop: float, duration: float) -> np.ndarray:
    """Exponential chirp of §5.2.1, unit amplitude.

    A full period at ``f_start`` first, then an exponential sweep to ``f_stop`` over the
    rest of ``duration``: f(τ) = f0·(f1/f0)^(τ/T), phase continuous at the junction.
    """
    t = np.asarray(t, dtype=float)
    t0 = 1.0 / f_start
    sweep = max(duration - t0, 1e-9)
    k = np.log(f_stop / f_start) / sweep
    tau = np.clip(t - t0, 0.0, None)
    phase = np.where(
        t < t0,
        2.0 * np.pi * f_start * t,
        2.0 * np.pi + 2.0 * np.pi * f_start * np.expm1(k * tau) / k,
    )
    out = np.sin(phase)
    out[(t < 0) | (t > duration)] = 0.0
    return out


def chirp_frequency(t: np.ndarray, f_start: float, f_stop: float, duration: float) -> np.ndarray:
    """Instantaneous frequency of :func:`chirp`, Hz."""
    t = np.asarray(t, dtype=float)
    t0 = 1.0 / f_start
    sweep = max(duration - t0, 1e-9)
    return np.where(
        t < t0, f_start, f_start * (f_stop / f_start) ** (np.clip(t - t0, 0, None) / sweep)
    )


def doublet(t: np.ndarray, width: float) -> np.ndarray:
    """Two-sided doublet (§5.3.5): +1, −1 for ``width`` each, a rest of 2·width, then the
    mirrored −1, +1. Zero mean and symmetric, so the vehicle ends where it started."""
    t = np.asarray(t, dtype=float)
    out = np.zeros_like(t)
    out[(t >= 0) & (t < width)] = 1.0
    out[(t >= width) & (t < 2 * width)] = -1.0
    out[(t >= 4 * width) & (t < 5 * width)] = -1.0
    out[(t >= 5 * width) & (t < 6 * width)] = 1.0
    return out


def doublet_duration(width: float) -> float:
    return 6.0 * width


def step(t: np.ndarray, duration: float) -> np.ndarray:
    """Unit step held for ``duration`` seconds."""
    t = np.asarray(t, dtype=float)
    return ((t >= 0) & (t < duration)).astype(float)


def multisine(
    t: np.ndarray, f_start: float, f_stop: float, duration: float, n_tones: int = 20
) -> np.ndarray:
    """Schroeder-phased multisine, unit peak (beyond the thesis).

    ``n_tones`` equally spaced harmonics of 1/duration spanning the band, equal power;
    Schroeder's phases φ_k = −π k(k−1)/K, which assume such a comb, keep the crest
    factor low (≈ 1.7 against ≈ 3 for random phases).
    """
    t = np.asarray(t, dtype=float)
    f0 = 1.0 / duration
    k_lo = max(1, int(np.ceil(f_start / f0)))
    k_hi = max(k_lo, int(np.floor(f_stop / f0)))
    stride = max(1, int(np.ceil((k_hi - k_lo + 1) / n_tones)))
    harmonics = np.arange(k_lo, k_hi + 1, stride)
    k = np.arange(1, len(harmonics) + 1)
    phases = -np.pi * k * (k - 1) / len(harmonics)
    sig = np.zeros_like(t)
    for h, ph in zip(harmonics, phases, strict=True):
        sig += np.cos(2 * np.pi * h * f0 * t + ph)
    peak = np.max(np.abs(sig)) if sig.size else 1.0
    sig = sig / (peak if peak > 0 else 1.0)
    sig[(t < 0) | (t > duration)] = 0.0
    return sig


def fade(t: np.ndarray, duration: float, fade_in: float, fade_out: float) -> np.ndarray:
    """Cosine amplitude envelope: 0 → 1 over ``fade_in``, 1 → 0 over the last ``fade_out``."""
    t = np.asarray(t, dtype=float)
    env = np.ones_like(t)
    if fade_in > 0:
        m = t < fade_in
        env[m] = 0.5 - 0.5 * np.cos(np.pi * np.clip(t[m], 0, None) / fade_in)
    if fade_out > 0:
        m = t > duration - fade_out
        env[m] = np.minimum(
            env[m], 0.5 - 0.5 * np.cos(np.pi * np.clip(duration - t[m], 0, None) / fade_out)
        )
    return env


def signal_duration(kind: int, t_rec: float, dbl_t: float) -> float:
    return doublet_duration(dbl_t) if kind == SIG_DOUBLET else t_rec


def generate(
    kind: int,
    t: np.ndarray,
    magnitude: float,
    f_start: float,
    f_stop: float,
    t_rec: float,
    fade_in: float = 0.0,
    fade_out: float = 0.0,
    dbl_t: float = 1.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    noise_hz: float = 1.0,
) -> np.ndarray:
    """The excitation at times ``t`` (s from its start), in the units of ``magnitude``.

    Gaussian noise of standard deviation ``noise``·``magnitude``, band-limited to
    ``noise_hz`` (:func:`band_limited_noise`), is added while the signal runs (§5.3.1),
    drawn from ``rng``.
    """
    duration = signal_duration(kind, t_rec, dbl_t)
    if kind == SIG_CHIRP:
        base = chirp(t, f_start, f_stop, duration)
    elif kind == SIG_DOUBLET:
        base = doublet(t, dbl_t)
    elif kind == SIG_STEP:
        base = step(t, duration)
    elif kind == SIG_MULTISINE:
        base = multisine(t, f_start, f_stop, duration)
    else:
        raise ValueError(f"unknown excitation signal {kind}")
    sig = magnitude * base * fade(t, duration, fade_in, fade_out)
    if noise > 0.0:
        gen = rng if rng is not None else np.random.default_rng(0)
        running = (np.asarray(t) >= 0) & (np.asarray(t) <= duration)
        sig = sig + running * band_limited_noise(t, noise * magnitude, noise_hz, gen)
    return sig


def band_limited_noise(
    t: np.ndarray, std: float, cutoff_hz: float, rng: np.random.Generator
) -> np.ndarray:
    """Gaussian noise of standard deviation ``std``, low-passed at ``cutoff_hz``.

    White noise at the loop rate would put most of its power where a rate loop that
    differentiates its error (§4.3) turns it into saturating kicks: with the Table 4.1
    gains, 10 % noise reaching 2 Hz and above saturates the virtual control so much that
    the vehicle loses its mean attitude and runs away. Limited to about 1 Hz it adds
    excitation without that (§5.3.1 asks for noise of 10 % of the amplitude, not for
    white noise).
    """
    t = np.asarray(t, dtype=float)
    white = rng.standard_normal(t.shape)
    if t.size < 8:
        return std * white
    fs = 1.0 / float(np.median(np.diff(t)))
    if cutoff_hz < 0.45 * fs:
        white = butter2_lowpass(white, cutoff_hz, fs)
    sd = float(np.std(white))
    return std * white / (sd if sd > 0 else 1.0)


def butter2_lowpass(x: np.ndarray, cutoff_hz: float, fs: float) -> np.ndarray:
    """Second-order Butterworth low-pass (bilinear, pre-warped), from rest.

    The filter ``scipy.signal.butter(2, cutoff_hz, fs=fs)`` designs, written out: the
    vehicle runs it when SYSTEMID starts, and importing scipy.signal there froze the
    control loop for seconds on a busy machine.
    """
    k = math.tan(math.pi * cutoff_hz / fs)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b1 = 2.0 * b0
    a1 = 2.0 * (k * k - 1.0) * norm
    a2 = (1.0 - math.sqrt(2.0) * k + k * k) * norm
    out = np.empty(len(x))
    x1 = x2 = y1 = y2 = 0.0
    for i, xi in enumerate(np.asarray(x, dtype=float).tolist()):
        yi = b0 * (xi + x2) + b1 * x1 - a1 * y1 - a2 * y2
        out[i] = yi
        x2, x1 = x1, xi
        y2, y1 = y1, yi
    return out
