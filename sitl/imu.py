"""The IMU's vibration and the filters a flight controller runs between it and the rate loop.

Readable reference of :mod:`sitl.fast.imu` (the compiled path the kernel runs; tests hold
the two together), its parameters, and their packing into the kernel's plant vector.

The IMU samples at the physics rate (``SCHED_LOOP_HZ`` times the physics steps per period,
at least ``SIM_RATE_HZ``), faster than the control loop, which reads the latest filtered
sample. Between them, as ArduPilot's ``AP_InertialSensor``:

* the harmonic notch ``INS_HNTCH_*`` (ArduPilot's ``HarmonicNotchFilter``: one
  ``NotchFilter`` per harmonic of the mask, all with the ``A`` and ``Q`` of the fundamental
  ``INS_HNTCH_FREQ``, centres moved once per control period, by at most 5 % each time,
  following the throttle (mode 1) or the mean rotor speed (modes 2 and 3, what an RPM
  sensor or ESC telemetry would report) or held (mode 0));
* then the gyro low-pass ``INS_GYRO_FILTER``: first order, exact discretisation, as the
  thesis's vehicle has it (``INS_GYRO_FLT_ORD`` 1, the default) or ArduPilot's
  second-order ``LowPassFilter2p`` (2).

The vibration, like ArduPilot SITL's ``SIM_VIB_*`` (whose meaning differs where this
vehicle knows more: it has real rotor speeds, so no ``SIM_VIB_MOT_MAX`` frequency is needed
to make them up): harmonics of the mean rotor rate, the ``n``-th of amplitude
``SIM_VIB_MOT_MAX · SIM_VIB_MOT_MULT^(n-1)`` at full rotor speed, scaled by the square of
the rotor speed (an imbalance's force), for each harmonic ``n`` of the mask
``SIM_VIB_MOT_HMNC``; and a frame resonance at ``SIM_VIB_FREQ_X/Y/Z`` of amplitude
``SIM_VIB_FREQ_AMP`` at full rotor speed, scaled alike. Each axis and harmonic starts at a
phase drawn from the vehicle's seed. The accelerometer gets the same vibration times
``SIM_VIB_ACC_RAT``. Everything is off by default (and the kernel then runs its plain path).

``INS_RAW_LOG_OPT`` logs every IMU sample of the gyro as ArduPilot's raw IMU logging does
(GYR records, pre-filter; bit 2 post-filter; bit 3 both, the post-filter samples under
instance 1), which ``hexagcs filters`` reads as it reads ArduCopter's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from sitl.fast import layout as L
from sitl.params import Param, declare

#: INS_HNTCH_MODE values (ArduPilot's numbers; 2 and 3 both follow the simulated rotors).
NOTCH_MODES = {0: "fixed", 1: "throttle", 2: "RPM sensor", 3: "ESC telemetry"}
#: INS_RAW_LOG_OPT bits (ArduPilot's): post-filter only, pre- and post-filter.
RAW_POST, RAW_PRE_POST = 4, 8

PARAMS = declare(
    Param(
        "SIM_VIB_MOT_MAX",
        0.0,
        0.0,
        1000.0,
        "deg/s",
        "gyro vibration at the rotor fundamental at full rotor speed (scales with the square "
        "of the mean rotor speed); 0 off",
    ),
    Param(
        "SIM_VIB_MOT_MULT",
        1.0,
        0.0,
        10.0,
        "",
        "amplitude of each rotor harmonic relative to the one below it",
    ),
    Param(
        "SIM_VIB_MOT_HMNC",
        1,
        1,
        255,
        "",
        "rotor harmonics that vibrate, a bit mask (bit 0 the fundamental, bit 1 the second…)",
        integer=True,
    ),
    Param("SIM_VIB_FREQ_X", 0.0, 0.0, 2000.0, "Hz", "frame resonance on roll; 0 off"),
    Param("SIM_VIB_FREQ_Y", 0.0, 0.0, 2000.0, "Hz", "frame resonance on pitch; 0 off"),
    Param("SIM_VIB_FREQ_Z", 0.0, 0.0, 2000.0, "Hz", "frame resonance on yaw; 0 off"),
    Param(
        "SIM_VIB_FREQ_AMP",
        10.0,
        0.0,
        1000.0,
        "deg/s",
        "frame resonance amplitude at full rotor speed (scales with its square)",
    ),
    Param(
        "SIM_VIB_ACC_RAT",
        5.0,
        0.0,
        100.0,
        "m/s²/(rad/s)",
        "accelerometer vibration per gyro vibration",
    ),
    Param(
        "INS_GYRO_FLT_ORD",
        1,
        1,
        2,
        "",
        "gyro low-pass: 1 first order (the thesis's), 2 ArduPilot's second-order LowPassFilter2p",
        integer=True,
        values={1: "first order", 2: "LowPassFilter2p"},
    ),
    Param("INS_HNTCH_ENABLE", 0, 0, 1, "", "harmonic notch on the gyro on (1)", integer=True),
    Param(
        "INS_HNTCH_MODE",
        1,
        0,
        3,
        "",
        "what the notch follows: 0 fixed, 1 throttle, 2 and 3 the rotor speed",
        integer=True,
        values=NOTCH_MODES,
    ),
    Param("INS_HNTCH_FREQ", 80.0, 10.0, 495.0, "Hz", "notch fundamental (at INS_HNTCH_REF)"),
    Param("INS_HNTCH_BW", 40.0, 5.0, 250.0, "Hz", "notch bandwidth of the fundamental"),
    Param("INS_HNTCH_ATT", 40.0, 5.0, 50.0, "dB", "notch attenuation at its centre"),
    Param(
        "INS_HNTCH_HMNCS",
        3,
        1,
        255,
        "",
        "harmonics notched, a bit mask (bit 0 the fundamental…; at most six notches)",
        integer=True,
    ),
    Param(
        "INS_HNTCH_REF",
        0.0,
        0.0,
        1.0,
        "",
        "throttle (0..1) at which the fundamental is INS_HNTCH_FREQ (mode 1); the rotor "
        "rate's scale (modes 2, 3); 0 holds the notch at INS_HNTCH_FREQ",
    ),
    Param(
        "INS_HNTCH_FM_RAT",
        1.0,
        0.1,
        1.0,
        "",
        "lowest fraction of INS_HNTCH_FREQ the throttle notch goes down to",
    ),
    Param(
        "INS_RAW_LOG_OPT",
        0,
        0,
        15,
        "",
        "log every IMU sample of the gyro (GYR records) when non-zero: pre-filter; "
        "bit 2 (4) post-filter; bit 3 (8) pre- and post-filter",
        integer=True,
    ),
)

#: The parameters that make the kernel take the full IMU path (any of them off default).
FULL_PATH_PARAMS = (
    "SIM_VIB_MOT_MAX",
    "SIM_VIB_FREQ_X",
    "SIM_VIB_FREQ_Y",
    "SIM_VIB_FREQ_Z",
    "INS_GYRO_FLT_ORD",
    "INS_HNTCH_ENABLE",
    "INS_RAW_LOG_OPT",
)


def full_path(p: Mapping[str, float]) -> bool:
    """Whether vibration, the notch, the second-order low-pass or the IMU record is on."""
    return bool(
        p["SIM_VIB_MOT_MAX"] > 0
        or p["SIM_VIB_FREQ_X"] > 0
        or p["SIM_VIB_FREQ_Y"] > 0
        or p["SIM_VIB_FREQ_Z"] > 0
        or int(p["INS_GYRO_FLT_ORD"]) == 2
        or p["INS_HNTCH_ENABLE"] > 0
        or p["INS_RAW_LOG_OPT"] > 0
    )


def records_imu(p: Mapping[str, float]) -> bool:
    """Whether every IMU sample is recorded for the log (INS_RAW_LOG_OPT)."""
    return int(p["INS_RAW_LOG_OPT"]) != 0


# -- ArduPilot's filters, readable -------------------------------------------------------
def lowpass2p_coefficients(cutoff_hz: float, fs: float) -> tuple[float, float, float]:
    """``b0, a1, a2`` of ArduPilot's ``LowPassFilter2p`` (``b1 = 2 b0``, ``b2 = b0``): a
    Butterworth by the bilinear transform, cutoff pre-warped; ``(1, 0, 0)`` passes the
    signal (cutoff not in ``(0, fs/2)``)."""
    if not 0.0 < cutoff_hz < 0.5 * fs:
        return 1.0, 0.0, 0.0
    ohm = math.tan(math.pi * cutoff_hz / fs)
    k = 2.0 * math.cos(math.pi / 4.0) * ohm
    c = 1.0 + k + ohm * ohm
    return ohm * ohm / c, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - k + ohm * ohm) / c


class LowPass2p:
    """ArduPilot's ``LowPassFilter2p`` on one signal, sample by sample (direct form II);
    the first sample sets the state of a filter that has seen it for ever."""

    def __init__(self, cutoff_hz: float, fs: float) -> None:
        self.b0, self.a1, self.a2 = lowpass2p_coefficients(cutoff_hz, fs)
        self.d1 = self.d2 = None

    def apply(self, x: float) -> float:
        if self.d1 is None:
            self.d1 = self.d2 = x / (1.0 + self.a1 + self.a2)
        d0 = x - self.d1 * self.a1 - self.d2 * self.a2
        y = self.b0 * (d0 + 2.0 * self.d1 + self.d2)
        self.d1, self.d2 = d0, self.d1
        return y


def notch_a_q(centre_hz: float, bandwidth_hz: float, attenuation_db: float) -> tuple[float, float]:
    """ArduPilot's ``A`` (square root of the gain at the centre) and ``Q`` of a notch whose
    bandwidth spans ``2 log2(fc / (fc - bw/2))`` octaves; ``Q`` 0 (no notch) when the centre
    is not above half the bandwidth."""
    a = 10.0 ** (-attenuation_db / 40.0)
    if centre_hz <= 0.5 * bandwidth_hz:
        return a, 0.0
    two = 2.0 ** (2.0 * math.log2(centre_hz / (centre_hz - 0.5 * bandwidth_hz)))
    return a, math.sqrt(two) / (two - 1.0)


def harmonic_a_q(freq_hz: float, bandwidth_hz: float, attenuation_db: float, fs: float):
    """``A`` and ``Q`` of ``HarmonicNotchFilter::init``: from the fundamental held in
    ``[0.52 bw, 0.48 fs]``."""
    fc = min(max(freq_hz, 0.52 * bandwidth_hz), 0.48 * fs)
    return notch_a_q(fc, bandwidth_hz, attenuation_db)


class Notch:
    """ArduPilot's ``NotchFilter`` on one signal (direct form I), its centre slewed by at
    most 5 % per change once running."""

    def __init__(self) -> None:
        self.centre = 0.0
        self.ready = False
        self.coef = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
        self.hist = None

    def init(self, fs: float, centre: float, a: float, q: float) -> None:
        if self.ready and centre == self.centre:
            return
        if self.ready and self.centre != 0.0:
            centre = min(max(centre, 0.95 * self.centre), self.centre / 0.95)
        if 2.0 < centre < 0.5 * fs and q > 0.0:
            omega = 2.0 * math.pi * centre / fs
            alpha = math.sin(omega) / (2.0 * q)
            b1 = -2.0 * math.cos(omega)
            self.coef = (1 + alpha * a * a, b1, 1 - alpha * a * a, 1 / (1 + alpha), b1, 1 - alpha)
            self.centre = centre
            self.ready = True
        else:
            self.ready = False

    def apply(self, x: float) -> float:
        if not self.ready or self.hist is None:
            self.hist = (x, x, x, x)
            return x
        b0, b1, b2, a0_inv, a1, a2 = self.coef
        x1, x2, y1, y2 = self.hist
        y = (x * b0 + x1 * b1 + x2 * b2 - y1 * a1 - y2 * a2) * a0_inv
        self.hist = (x, x1, y, y1)
        return y


class HarmonicNotch:
    """ArduPilot's ``HarmonicNotchFilter`` on one signal: a :class:`Notch` per harmonic of
    the mask (at most six), run in order; :meth:`update` moves them to a new fundamental."""

    def __init__(self, freq_hz, bandwidth_hz, attenuation_db, harmonics, fs) -> None:
        self.fs = fs
        self.a, self.q = harmonic_a_q(freq_hz, bandwidth_hz, attenuation_db, fs)
        self.harmonics = int(harmonics)
        self.notches = [Notch() for _ in range(L.NOTCH_MAX)]
        self.enabled = 0

    def update(self, fundamental_hz: float) -> None:
        limit = 0.48 * self.fs
        fc = min(max(fundamental_hz, 1.0), limit)
        used = 0
        for i in range(16):
            if used < L.NOTCH_MAX and self.harmonics >> i & 1 and fc * (i + 1) < limit:
                self.notches[used].init(self.fs, fc * (i + 1), self.a, self.q)
                used += 1
        self.enabled = used

    def apply(self, x: float) -> float:
        for n in self.notches[: self.enabled]:
            x = n.apply(x)
        return x


def notch_fundamental(p: Mapping[str, float], throttle: float, omega: float) -> float:
    """The fundamental (Hz) the notch asks for at a throttle (0..1) and mean rotor speed
    (rad/s): see :func:`sitl.fast.imu.notch_fundamental`."""
    freq, ref, mode = p["INS_HNTCH_FREQ"], p["INS_HNTCH_REF"], int(p["INS_HNTCH_MODE"])
    if ref <= 0.0 or mode == 0:
        return freq
    if mode == 1:
        return freq * max(p["INS_HNTCH_FM_RAT"], math.sqrt(max(throttle, 0.0) / ref))
    return max(freq, ref * omega / (2.0 * math.pi))


# -- vibration, readable ------------------------------------------------------------------
def harmonic_amplitudes(p: Mapping[str, float]) -> np.ndarray:
    """Gyro amplitude (rad/s) of each of the first :data:`~sitl.fast.layout.VIB_HARMONICS`
    rotor harmonics at full rotor speed (0 for those not in the mask)."""
    amp = np.zeros(L.VIB_HARMONICS)
    mask = int(p["SIM_VIB_MOT_HMNC"])
    base = math.radians(p["SIM_VIB_MOT_MAX"])
    for h in range(L.VIB_HARMONICS):
        if mask >> h & 1:
            amp[h] = base * p["SIM_VIB_MOT_MULT"] ** h
    return amp


def vibration_series(
    p: Mapping[str, float],
    omega: np.ndarray,
    dt: float,
    omega_max: float,
    phases: np.ndarray,
) -> np.ndarray:
    """The gyro vibration (n x 3, rad/s) for mean rotor speeds ``omega`` (one per sample).

    ``phases``: (3, VIB_HARMONICS + 1), each axis's phase per harmonic, then its resonance's
    start. The phase of the fundamental is the running sum of ``omega dt``.
    """
    omega = np.asarray(omega, dtype=float)
    phi = np.cumsum(omega) * dt
    n = np.arange(1, L.VIB_HARMONICS + 1)
    amp = harmonic_amplitudes(p)
    scale = (omega / omega_max) ** 2
    out = np.zeros((omega.size, 3))
    t = np.arange(1, omega.size + 1) * dt
    for j, name in enumerate(("SIM_VIB_FREQ_X", "SIM_VIB_FREQ_Y", "SIM_VIB_FREQ_Z")):
        h = np.sin(phi[:, None] * n + phases[j, : L.VIB_HARMONICS]) @ amp
        f_res = p[name]
        if f_res > 0:
            res = math.radians(p["SIM_VIB_FREQ_AMP"])
            h = h + res * np.sin(2 * math.pi * f_res * t + phases[j, L.VIB_HARMONICS])
        out[:, j] = scale * h
    return out


def full_rotor_speed(kv: float, kt: float, res: float, kq: float, volts: float) -> float:
    """Steady rotor speed (rad/s) at ``volts`` from (3.33): ``kt (V - kv ω)/R = kq ω²``."""
    a = kq * res / kt
    return (-kv + math.sqrt(kv * kv + 4.0 * a * volts)) / (2.0 * a)


def draw_phases(rng: np.random.Generator) -> np.ndarray:
    """The vibration's start phases (3, VIB_HARMONICS + 1), uniform, from its own stream."""
    return rng.uniform(-math.pi, math.pi, size=(3, L.VIB_HARMONICS + 1))


def pack(pp: np.ndarray, p: Mapping[str, float], fs: float, omega_max: float, phases) -> None:
    """Write the IMU's parameters into the plant vector ``pp`` (all zero when off)."""
    if not full_path(p):
        return
    pp[L.PP_IMU_EXT] = 1.0
    pp[L.PP_IMU_REC] = 1.0 if records_imu(p) else 0.0
    pp[L.PP_IMU_HZ] = fs
    vib = p["SIM_VIB_MOT_MAX"] > 0 or any(p[f"SIM_VIB_FREQ_{a}"] > 0 for a in ("X", "Y", "Z"))
    pp[L.PP_VIB_ON] = 1.0 if vib else 0.0
    pp[L.PP_VIB_W2INV] = 1.0 / (omega_max * omega_max)
    pp[L.PP_VIB_ACC] = p["SIM_VIB_ACC_RAT"]
    pp[L.PP_VIB_AMP : L.PP_VIB_AMP + L.VIB_HARMONICS] = harmonic_amplitudes(p)
    th = phases[:, : L.VIB_HARMONICS]
    pp[L.PP_VIB_COS : L.PP_VIB_COS + 3 * L.VIB_HARMONICS] = np.cos(th).ravel()
    pp[L.PP_VIB_SIN : L.PP_VIB_SIN + 3 * L.VIB_HARMONICS] = np.sin(th).ravel()
    pp[L.PP_RES_AMP] = math.radians(p["SIM_VIB_FREQ_AMP"])
    for j, a in enumerate(("X", "Y", "Z")):
        pp[L.PP_RES_W + j] = 2.0 * math.pi * p[f"SIM_VIB_FREQ_{a}"]
    pp[L.PP_LPF_ORD] = int(p["INS_GYRO_FLT_ORD"])
    pp[L.PP_LPF_B0], pp[L.PP_LPF_A1], pp[L.PP_LPF_A2] = lowpass2p_coefficients(
        p["INS_GYRO_FILTER"], fs
    )
    pp[L.PP_HN_ON] = 1.0 if p["INS_HNTCH_ENABLE"] > 0 else 0.0
    pp[L.PP_HN_MODE] = int(p["INS_HNTCH_MODE"])
    pp[L.PP_HN_FREQ] = p["INS_HNTCH_FREQ"]
    pp[L.PP_HN_REF] = p["INS_HNTCH_REF"]
    pp[L.PP_HN_FMRAT] = p["INS_HNTCH_FM_RAT"]
    pp[L.PP_HN_A], pp[L.PP_HN_Q] = harmonic_a_q(
        p["INS_HNTCH_FREQ"], p["INS_HNTCH_BW"], p["INS_HNTCH_ATT"], fs
    )
    pp[L.PP_HN_HMNCS] = int(p["INS_HNTCH_HMNCS"])


def start_phases(aux: np.ndarray, phases: np.ndarray) -> None:
    """Each axis's resonance starts at its drawn phase (the harmonics' are in ``pp``)."""
    aux[L.AX_RES_PHI : L.AX_RES_PHI + 3] = phases[:, L.VIB_HARMONICS]
