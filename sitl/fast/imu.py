"""The compiled IMU path: vibration, the onboard gyro filters and the IMU-rate record.

Taken instead of the plain first-order filters of :func:`sitl.fast.kernel.physics_step`
when any of :mod:`sitl.imu`'s features is on (``PP_IMU_EXT``). Every physics step is one
IMU sample: the gyro and accelerometer read the state, bias and noise exactly as on the
plain path, then the vibration of :func:`vibration` is added, and the gyro goes through the
harmonic notch and then the low-pass (ArduPilot's order: the low-pass last, so that it
smooths what the notch leaves) before the rate loop reads it. The notch's centres follow
the throttle or the rotor speed once per control period (:func:`notch_update`).

:mod:`sitl.imu` is the readable form of the same filters and vibration; tests hold the two
together and hold both to ArduPilot's filters as :mod:`hexagcs.filters.digital` models them.
"""

from __future__ import annotations

import math

from numba import njit

from sitl.fast.layout import (
    AX_ACC,
    AX_GYR,
    AX_IMU_INIT,
    AX_LPF2,
    AX_NOTCH,
    AX_RAW,
    AX_RES_PHI,
    AX_VIB_PHI,
    NOTCH_CENTRE,
    NOTCH_COEF,
    NOTCH_HIST,
    NOTCH_INIT,
    NOTCH_MAX,
    NOTCH_ON,
    NOTCH_STRIDE,
    PP_ABX,
    PP_ACC_ALPHA,
    PP_DT,
    PP_GBX,
    PP_GYR_ALPHA,
    PP_HN_A,
    PP_HN_FMRAT,
    PP_HN_FREQ,
    PP_HN_HMNCS,
    PP_HN_MODE,
    PP_HN_ON,
    PP_HN_Q,
    PP_HN_REF,
    PP_IMU_HZ,
    PP_IMU_REC,
    PP_LPF_A1,
    PP_LPF_A2,
    PP_LPF_B0,
    PP_LPF_ORD,
    PP_RES_AMP,
    PP_RES_W,
    PP_VIB_ACC,
    PP_VIB_AMP,
    PP_VIB_COS,
    PP_VIB_ON,
    PP_VIB_SIN,
    PP_VIB_W2INV,
    VIB_HARMONICS,
)

TWO_PI = 2.0 * math.pi
#: ArduPilot keeps a harmonic notch's fundamental below this fraction of the sample rate.
NYQUIST_FRACTION = 0.48
#: ArduPilot's largest relative move of a notch's centre per update.
NOTCH_MAX_SLEW = 0.05


@njit(cache=True, _nrt=False)
def mean_rotor_speed(x, n) -> float:
    """Mean of the ``n`` rotor speeds in the state (rad/s)."""
    s = 0.0
    for i in range(n):
        s += x[12 + i]
    return s / n


@njit(cache=True, _nrt=False)
def vibration(omega, aux, pp, out):
    """Advance the vibration by one IMU sample and write the gyro's share per axis (rad/s).

    The rotor harmonics: ``sum_n A_n (ω/ω_max)² sin(n φ + θ_jn)`` on axis ``j``, with ``φ``
    the phase of the mean rotor speed ``ω`` (the fundamental, ``ω/2π`` Hz) and ``θ_jn``
    phases drawn once from the seed; ``sin(nφ)``, ``cos(nφ)`` by the angle-addition
    recurrence, two library calls per sample whatever the harmonics. The frame resonance:
    ``A_r (ω/ω_max)² sin(ψ_j)`` at its own fixed frequency per axis.
    """
    dt = pp[PP_DT]
    phi = aux[AX_VIB_PHI] + omega * dt
    if phi > math.pi:
        phi -= TWO_PI * math.floor((phi + math.pi) / TWO_PI)
    aux[AX_VIB_PHI] = phi
    scale = omega * omega * pp[PP_VIB_W2INV]
    s1 = math.sin(phi)
    c1 = math.cos(phi)
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    sn = s1
    cn = c1
    for h in range(VIB_HARMONICS):
        a = pp[PP_VIB_AMP + h]
        if a != 0.0:
            for j in range(3):
                k = j * VIB_HARMONICS + h
                out[j] += a * (sn * pp[PP_VIB_COS + k] + cn * pp[PP_VIB_SIN + k])
        sn, cn = sn * c1 + cn * s1, cn * c1 - sn * s1
    ar = pp[PP_RES_AMP]
    for j in range(3):
        w = pp[PP_RES_W + j]
        if w > 0.0:
            psi = aux[AX_RES_PHI + j] + w * dt
            if psi > math.pi:
                psi -= TWO_PI
            aux[AX_RES_PHI + j] = psi
            out[j] += ar * math.sin(psi)
        out[j] *= scale


@njit(cache=True, _nrt=False)
def notch_apply(aux, base, j, sample, first) -> float:
    """One sample of axis ``j`` through the notch at ``aux[base:]`` (ArduPilot's
    ``NotchFilter::apply``, direct form I); the first sample, and any while the notch is not
    set up, passes and fills the history."""
    h = base + NOTCH_HIST + 4 * j
    if first or aux[base + NOTCH_INIT] < 0.5:
        aux[h] = sample
        aux[h + 1] = sample
        aux[h + 2] = sample
        aux[h + 3] = sample
        return sample
    c = base + NOTCH_COEF
    x1, x2, y1, y2 = aux[h], aux[h + 1], aux[h + 2], aux[h + 3]
    y = (
        sample * aux[c] + x1 * aux[c + 1] + x2 * aux[c + 2] - y1 * aux[c + 4] - y2 * aux[c + 5]
    ) * aux[c + 3]
    aux[h], aux[h + 1], aux[h + 2], aux[h + 3] = sample, x1, y, y1
    return y


@njit(cache=True, _nrt=False)
def notch_init(aux, base, fs, centre, a, q) -> None:
    """ArduPilot's ``NotchFilter::init_with_A_and_Q``: the new centre, slewed by at most
    5 % from the last once running, and the biquad for it; a centre outside (2 Hz, fs/2)
    leaves the notch not set up (it passes, and restarts without slew)."""
    old = aux[base + NOTCH_CENTRE]
    was = aux[base + NOTCH_INIT] > 0.5
    if was and old == centre:
        return
    if was and old != 0.0:
        centre = min(max(centre, old * (1.0 - NOTCH_MAX_SLEW)), old / (1.0 - NOTCH_MAX_SLEW))
    if centre > 2.0 and centre < 0.5 * fs and q > 0.0:
        omega = TWO_PI * centre / fs
        alpha = math.sin(omega) / (2.0 * q)
        c = base + NOTCH_COEF
        aux[c] = 1.0 + alpha * a * a
        aux[c + 1] = -2.0 * math.cos(omega)
        aux[c + 2] = 1.0 - alpha * a * a
        aux[c + 3] = 1.0 / (1.0 + alpha)
        aux[c + 4] = aux[c + 1]
        aux[c + 5] = 1.0 - alpha
        aux[base + NOTCH_CENTRE] = centre
        aux[base + NOTCH_INIT] = 1.0
    else:
        aux[base + NOTCH_INIT] = 0.0


@njit(cache=True, _nrt=False)
def notch_fundamental(pp, throttle, omega) -> float:
    """The fundamental the harmonic notch asks for (Hz), as ArduCopter's dynamic notch
    update: held at INS_HNTCH_FREQ (mode 0, or a reference of 0); in throttle mode
    ``FREQ · max(FM_RAT, sqrt(throttle / REF))``; following the rotor speed (modes 2, 3)
    ``max(FREQ, REF · mean rotor rate in Hz)``."""
    freq = pp[PP_HN_FREQ]
    ref = pp[PP_HN_REF]
    mode = int(pp[PP_HN_MODE])
    if ref <= 0.0 or mode == 0:
        return freq
    if mode == 1:
        return freq * max(pp[PP_HN_FMRAT], math.sqrt(max(throttle, 0.0) / ref))
    return max(freq, ref * omega / TWO_PI)


@njit(cache=True, _nrt=False)
def notch_update(aux, pp, fundamental) -> None:
    """``HarmonicNotchFilter::update``: one notch per harmonic of the mask, in order, at
    ``n`` times the fundamental (held in [1 Hz, 0.48 fs]); a harmonic at or above 0.48 fs and
    every one after it do not run."""
    fs = pp[PP_IMU_HZ]
    limit = NYQUIST_FRACTION * fs
    fc = min(max(fundamental, 1.0), limit)
    mask = int(pp[PP_HN_HMNCS])
    used = 0
    for i in range(16):
        if used >= NOTCH_MAX:
            break
        if mask >> i & 1:
            centre = fc * (i + 1)
            if centre < limit:
                base = AX_NOTCH + used * NOTCH_STRIDE
                notch_init(aux, base, fs, centre, pp[PP_HN_A], pp[PP_HN_Q])
                aux[base + NOTCH_ON] = 1.0
                used += 1
    for k in range(used, NOTCH_MAX):
        aux[AX_NOTCH + k * NOTCH_STRIDE + NOTCH_ON] = 0.0


@njit(cache=True, _nrt=False)
def lpf2p_apply(aux, j, sample, b0, a1, a2) -> float:
    """ArduPilot's ``DigitalBiquadFilter::apply`` (``LowPassFilter2p``), direct form II."""
    k = AX_LPF2 + 2 * j
    d1, d2 = aux[k], aux[k + 1]
    d0 = sample - d1 * a1 - d2 * a2
    y = d0 * b0 + d1 * 2.0 * b0 + d2 * b0
    aux[k] = d0
    aux[k + 1] = d1
    return y


@njit(cache=True, fastmath={"nsz", "arcp", "contract", "afn", "reassoc"}, _nrt=False)
def imu_sample(x, aux, pp, f, noise_row, has_noise, n, vib, rec, ix) -> None:
    """One IMU sample on the full path (see the module docstring); row ``ix`` of ``rec``
    (n x 6) receives the pre- and post-filter gyro when the IMU is recorded and ``rec``
    has that row (a batch of vehicles records none)."""
    if pp[PP_VIB_ON] > 0.5:
        vibration(mean_rotor_speed(x, n), aux, pp, vib)
    first = aux[AX_IMU_INIT] < 0.5
    aux[AX_IMU_INIT] = 1.0
    ag = pp[PP_GYR_ALPHA]
    aa = pp[PP_ACC_ALPHA]
    order2 = pp[PP_LPF_ORD] > 1.5
    notch_on = pp[PP_HN_ON] > 0.5
    record = pp[PP_IMU_REC] > 0.5 and ix < rec.shape[0]
    for j in range(3):
        gyro = x[9 + j] + pp[PP_GBX + j]
        acc = f[j] + pp[PP_ABX + j]
        if has_noise:
            gyro += noise_row[j]
            acc += noise_row[3 + j]
        if pp[PP_VIB_ON] > 0.5:
            gyro += vib[j]
            acc += pp[PP_VIB_ACC] * vib[j]
        aux[AX_RAW + j] = gyro
        g = gyro
        if notch_on:
            for k in range(NOTCH_MAX):
                base = AX_NOTCH + k * NOTCH_STRIDE
                if aux[base + NOTCH_ON] > 0.5:
                    g = notch_apply(aux, base, j, g, first)
        if order2:
            b0, a1, a2 = pp[PP_LPF_B0], pp[PP_LPF_A1], pp[PP_LPF_A2]
            if first:
                # ArduPilot's reset on the first sample: the state of a filter that has
                # seen this value for ever
                v = g / (1.0 + a1 + a2)
                aux[AX_LPF2 + 2 * j] = v
                aux[AX_LPF2 + 2 * j + 1] = v
            aux[AX_GYR + j] = lpf2p_apply(aux, j, g, b0, a1, a2)
        else:
            aux[AX_GYR + j] += ag * (g - aux[AX_GYR + j])
        aux[AX_ACC + j] += aa * (acc - aux[AX_ACC + j])
        if record:
            rec[ix, j] = gyro
            rec[ix, 3 + j] = aux[AX_GYR + j]
