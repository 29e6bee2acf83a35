"""PX4's rate plant as a grey box: the parts the vehicle's parameters give, the rest fitted.

From the rate controller's output (``vehicle_torque_setpoint``, normalised) to the rate it
is fed back (``vehicle_angular_velocity``), a PX4 multirotor is

    G(s) = K · 1/(τ s + 1) · 1/(s + a) · H_g(s) · e^(−Td s)

- H_g: the gyro low-pass ``IMU_GYRO_CUTOFF``, PX4's ``LowPassFilter2p`` (a second-order
  Butterworth, bilinear at the gyro's rate, the loop rate); known. In the continuous model
  it is the analogue Butterworth at the pre-warped cutoff, which the bilinear filter equals
  up to the warping of the frequency axis (0.3 % at 12 Hz for 40 Hz at 250 Hz);
- 1/(τ s + 1): the motors. PX4's SIH filters each motor's thrust through a first-order lag
  of ``SIH_T_TAU``; where that parameter exists it is known, elsewhere it is fitted;
- 1/(s + a): the body, rate damped by ``SIH_KDW`` over the axis's inertia ``SIH_I..``
  (known in SIH, fitted elsewhere);
- K (torque effectiveness over inertia, the allocation included) and Td (the pipeline's
  pure delay, sensor to actuator, beyond the hold) are fitted. Td may come out negative,
  down to one hold: SIH steps its motors' lag explicitly (the new set-point moves the
  thrust in the step it arrives), which leads the continuous lag by about half a step.

The hold of the sampled output is not part of G: the loop checks add it
(:func:`hexagcs.tune.controllers.base.flown_loop_response`) and the step simulation flies
it, as for every identified plant. The fit minimises Σ w·|ln(G·Z/H)|² over the band the
excitation swept (2–12 Hz at most, the crossover's neighbourhood), H the frequency
response measured with the excitation as instrument
(:func:`hexagcs.ident.closedloop.excitation_response`, P_ry/P_ru: unbiased by the gyro
noise the loop feeds back), Z the hold of the logged torque set-point and w the coherence
weight. With K and Td free and the lags fixed, the model cannot trade a missing lag for a
slower pole, which is what the black-box models did near the crossover.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, signal

from hexagcs.autopilots.px4.refine import (  # noqa: F401  (the refinement's, as the plant's)
    REFINE_FF,
    REFINE_GM_DB,
    REFINE_KD,
    REFINE_KI,
    REFINE_KP,
    REFINE_SCORED,
    REFINE_TRACK_SHARE,
    StackedGains,
    refine_candidates,
)
from hexagcs.campaigns import datasets
from hexagcs.continuous import ContinuousModel
from hexagcs.errors import HexaError
from hexagcs.ident.closedloop import SpectralEstimate, excitation_response
from hexagcs.ident.d2c import c2d_zoh
from hexagcs.ident.model import Model

#: The band around the rate loop's crossover the fit and its check use (Hz): from 1 Hz, where
#: a yaw chirp (0.5-6 Hz) leaves most of its power, to 12 Hz.
BAND_HZ = (1.0, 12.0)
#: Share of the excitation's peak power a frequency needs to count as swept: past the end
#: of a chirp the other axes' chirps still reach the rate, and the ratio is theirs.
SWEPT_SHARE = 0.05
#: Narrowest band (highest over lowest frequency) a delay is fitted over: across an octave
#: or so the delay and the gain's phase trade off, and Td is held at the lead of SIH's
#: explicit step, half a hold, instead (what roll and pitch fitted over 2-8 Hz: −0.7 to
#: −2.8 ms at 250 Hz).
MIN_DELAY_BAND = 2.5
#: Largest pure delay fitted (s): ten samples at 250 Hz.
MAX_DELAY_S = 0.04
#: Bounds of the fitted motor time constant and body damping where no SIH parameter gives
#: them (s and 1/s).
TAU_BOUNDS = (0.005, 0.2)
DAMPING_BOUNDS = (0.0, 2 * math.pi)
#: PX4's defaults where a log lacks the parameter.
GYRO_CUTOFF_HZ = 40.0
INERTIA_PARAM = {"roll": "SIH_IXX", "pitch": "SIH_IYY", "yaw": "SIH_IZZ"}


class GreyBoxError(HexaError):
    """No grey box could be fitted (no excitation, no swept band)."""


@dataclass(frozen=True)
class KnownParts:
    """What the vehicle's parameters say of one axis's rate plant.

    ``motor_tau_s`` and ``damping`` are None where no parameter gives them (a real vehicle:
    they are fitted then)."""

    rate_hz: float
    gyro_cutoff_hz: float
    motor_tau_s: float | None
    damping: float | None

    @classmethod
    def from_params(cls, params: Mapping[str, float], axis: str, rate_hz: float) -> KnownParts:
        """The known parts for ``axis`` from a vehicle's parameters at loop rate ``rate_hz``."""

        def get(name: str) -> float | None:
            v = params.get(name)
            return None if v is None or not math.isfinite(float(v)) else float(v)

        cutoff = get("IMU_GYRO_CUTOFF")
        tau = get("SIH_T_TAU")
        kdw, inertia = get("SIH_KDW"), get(INERTIA_PARAM.get(axis, ""))
        damping = kdw / inertia if kdw is not None and inertia and inertia > 0 else None
        return cls(
            rate_hz=float(rate_hz),
            gyro_cutoff_hz=GYRO_CUTOFF_HZ if cutoff is None else cutoff,
            motor_tau_s=tau if tau is not None and tau > 0 else None,
            damping=damping,
        )

    def gyro_filter(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """H_g as a continuous (num, den): the analogue Butterworth at the cutoff pre-warped
        for the gyro's rate, (1, 1) when the filter is off or above the Nyquist frequency."""
        fc, fs = self.gyro_cutoff_hz, self.rate_hz
        if not (0.0 < fc < 0.5 * fs):
            return np.ones(1), np.ones(1)
        wa = 2.0 * fs * math.tan(math.pi * fc / fs)
        return np.array([wa * wa]), np.array([1.0, math.sqrt(2.0) * wa, wa * wa])

    def gyro_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """PX4's ``LowPassFilter2p`` at the gyro's rate, exactly, at ``omega`` (rad/s)."""
        w = np.asarray(omega, dtype=float)
        fc, fs = self.gyro_cutoff_hz, self.rate_hz
        if not (0.0 < fc < 0.5 * fs):
            return np.ones(w.shape, dtype=complex)
        b, a = signal.butter(2, fc, fs=fs)
        return signal.freqz(b, a, worN=w / (2 * math.pi), fs=fs)[1]


@dataclass(frozen=True)
class GreyBox:
    """A fitted grey box: K, Td and the lags (known or fitted), and the response it was
    fitted to (``frf``, the band's frequencies only)."""

    known: KnownParts
    gain: float
    delay_s: float
    motor_tau_s: float
    damping: float
    frf: SpectralEstimate
    hold_ts: float
    cost: float
    fitted: tuple[str, ...]

    @property
    def continuous(self) -> ContinuousModel:
        """G(s) as num/den·e^(−Td s), the gyro filter as its analogue equivalent; a
        negative Td (a lead) as the zero (1 − Td·s), which matches e^(−Td s) within 0.1°
        and 0.1 dB up to ω·|Td| = 0.15 (12 Hz for 2 ms) and over-states the gain above."""
        gn, gd = self.known.gyro_filter()
        den = np.polymul(np.polymul([self.motor_tau_s, 1.0], [1.0, self.damping]), gd)
        num = self.gain * np.asarray(gn, dtype=float)
        delay = float(self.delay_s)
        if delay < 0:
            num, delay = np.polymul(num, [-delay, 1.0]), 0.0
        return ContinuousModel(num / den[0], den / den[0], delay)

    def body(self) -> ContinuousModel:
        """G without the gyro filter: what the rotors and the body make of the torque
        set-point, the true rate (a lead as the zero (1 − Td·s), as in ``continuous``)."""
        num = np.array([self.gain])
        den = np.polymul([self.motor_tau_s, 1.0], [1.0, self.damping])
        delay = float(self.delay_s)
        if delay < 0:
            num, delay = np.polymul(num, [-delay, 1.0]), 0.0
        return ContinuousModel(num / den[0], den / den[0], delay)

    def response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """G(jω) with PX4's discrete gyro filter exactly (the model as fitted)."""
        return _response(
            np.asarray(omega, dtype=float), self.known, self.gain, self.delay_s,
            self.motor_tau_s, self.damping,
        )  # fmt: skip


def _response(w, known: KnownParts, gain, delay, tau, damping) -> NDArray[np.complex128]:
    s = 1j * w
    return gain * known.gyro_response(w) / ((tau * s + 1.0) * (s + damping)) * np.exp(-s * delay)


def hold_response(omega: ArrayLike, hold_ts: float) -> NDArray[np.complex128]:
    """The zero-order hold of ``hold_ts`` seconds, (1 − e^(−jωT))/(jωT)."""
    w = np.asarray(omega, dtype=float)
    if hold_ts <= 0:
        return np.ones(w.shape, dtype=complex)
    return (1 - np.exp(-1j * w * hold_ts)) / (1j * w * hold_ts)


def swept_response(
    u: ArrayLike, y: ArrayLike, r: ArrayLike, fs: float, band_hz: tuple[float, float] = BAND_HZ
) -> SpectralEstimate:
    """P_ry/P_ru at the frequencies of ``band_hz`` the excitation ``r`` swept (its power
    at least :data:`SWEPT_SHARE` of its peak there) with a coherence weight above zero."""
    r = np.asarray(r, dtype=float)
    est = excitation_response(np.asarray(u, float), np.asarray(y, float), r, fs)
    f_r, p_rr = signal.welch(r - r.mean(), fs=fs, nperseg=min(r.size, max(256, r.size // 8)))
    p = np.interp(est.f, f_r, p_rr)
    in_band = (est.f >= band_hz[0]) & (est.f <= band_hz[1])
    peak = float(np.max(p[in_band])) if np.any(in_band) else 0.0
    keep = in_band & (p >= SWEPT_SHARE * peak) & (est.weight > 0)
    return SpectralEstimate(
        est.f[keep], est.H[keep], est.coherence[keep], est.weight[keep], est.method
    )


def fit_grey_box(
    u: ArrayLike,
    y: ArrayLike,
    r: ArrayLike | None,
    fs: float,
    known: KnownParts,
    hold_ts: float = 0.0,
    band_hz: tuple[float, float] = BAND_HZ,
) -> GreyBox:
    """Fit K and Td (and τ, a where ``known`` lacks them) to the excitation-instrument
    response of one axis's record: ``u`` the torque set-point, ``y`` the rate, ``r`` the
    excitation, sampled at ``fs``; ``hold_ts`` the torque set-point's hold (the loop
    period; default one sample).

    Raises
    ------
    GreyBoxError
        Without an excitation, or with too few swept frequencies in ``band_hz``.
    """
    if r is None:
        raise GreyBoxError("the grey box is fitted with the excitation as instrument: none")
    frf = swept_response(u, y, r, fs, band_hz)
    # the lags no parameter gives are fitted with K (and Td)
    lags = [n for n, v in (("motor_tau_s", known.motor_tau_s), ("damping", known.damping))
            if v is None]  # fmt: skip
    hold = hold_ts if hold_ts > 0 else 1.0 / fs
    fit_delay = frf.f.size > 0 and frf.f[-1] >= MIN_DELAY_BAND * frf.f[0]
    n_par = 1 + int(fit_delay) + len(lags)
    if frf.f.size < n_par + 2:
        raise GreyBoxError(
            f"too few swept frequencies ({frf.f.size}) in {band_hz[0]:g}-{band_hz[1]:g} Hz"
        )
    w = 2 * math.pi * frf.f
    target = frf.H / hold_response(w, hold)
    sq = np.sqrt(frf.weight)
    n_head = 2 if fit_delay else 1

    def unpack(theta):
        vals = dict(zip(lags, theta[n_head:], strict=True))
        tau = vals.get("motor_tau_s", known.motor_tau_s)
        damping = vals.get("damping", known.damping)
        delay = theta[1] if fit_delay else -0.5 * hold
        return math.exp(theta[0]), delay, tau, damping

    def residual(theta):
        g = _response(w, known, *unpack(theta))
        e = np.log(g / target)
        return np.concatenate((sq * e.real, sq * e.imag))

    tau0 = known.motor_tau_s if known.motor_tau_s is not None else 0.03
    a0 = known.damping if known.damping is not None else 1.0
    shape = _response(w, known, 1.0, 0.0, tau0, a0)
    k0 = math.log(float(np.median(np.abs(target / shape))))
    head = [(k0, -50.0, 50.0)] + ([(0.0, -hold, MAX_DELAY_S)] if fit_delay else [])
    start = {"motor_tau_s": tau0, "damping": a0}
    bounds = {"motor_tau_s": TAU_BOUNDS, "damping": DAMPING_BOUNDS}
    x0 = [h[0] for h in head] + [start[n] for n in lags]
    lo = [h[1] for h in head] + [bounds[n][0] for n in lags]
    hi = [h[2] for h in head] + [bounds[n][1] for n in lags]
    res = optimize.least_squares(residual, x0, bounds=(lo, hi), method="trf", x_scale="jac")
    gain, delay, tau, damping = unpack(res.x)
    cost = float(np.sum(res.fun**2) / np.sum(frf.weight))
    fitted = ("gain", *(("delay_s",) if fit_delay else ()), *lags)
    return GreyBox(known, gain, float(delay), float(tau), float(damping), frf, hold, cost,
                   fitted)  # fmt: skip


@dataclass(frozen=True)
class FrfCheck:
    """How a model's response differs from the measured one over the band: weighted mean
    and RMS of the phase error (degrees, model minus measurement: negative lags more) and
    of the magnitude error (dB), and the phase error at ``at_hz``."""

    band_hz: tuple[float, float]
    phase_mean_deg: float
    phase_rms_deg: float
    mag_mean_db: float
    mag_rms_db: float
    phase_at_deg: float
    at_hz: float


def frf_check(
    response: NDArray[np.complex128], frf: SpectralEstimate, hold_ts: float, at_hz: float = 6.0
) -> FrfCheck:
    """Compare a model's G(jω) at ``frf.f`` (``response``) with the measured ``frf``
    (which holds the torque set-point's hold of ``hold_ts``), weighted by coherence."""
    w = 2 * math.pi * frf.f
    ratio = response * hold_response(w, hold_ts) / frf.H
    ph = np.degrees(np.angle(ratio))
    mg = 20 * np.log10(np.abs(ratio))
    wt = frf.weight / np.sum(frf.weight)
    at = float(np.interp(at_hz, frf.f, ph)) if frf.f[0] <= at_hz <= frf.f[-1] else math.nan
    return FrfCheck(
        (float(frf.f[0]), float(frf.f[-1])),
        float(np.sum(wt * ph)),
        float(np.sqrt(np.sum(wt * ph**2))),
        float(np.sum(wt * mg)),
        float(np.sqrt(np.sum(wt * mg**2))),
        at,
        at_hz,
    )


def grey_box_model(box: GreyBox, ts: float, axis: str | None, n_samples: int = 0) -> Model:
    """The grey box as an identified :class:`~hexagcs.ident.model.Model` sampled at ``ts``
    (ZOH), named ``greybox(px4)``, for validation and design beside the other models."""
    cont = box.continuous
    with np.errstate(over="ignore", invalid="ignore"):
        b, f = c2d_zoh(cont.num, cont.den, cont.delay, ts)
    values = [box.gain, box.delay_s, box.motor_tau_s, box.damping]
    names = ["K", "Td", "Tm", "a"]
    return Model(
        structure="greybox", orders={"type": "px4"}, Ts=float(ts), a=[1.0], b=b, f=f,
        params=np.asarray(values), param_names=names, noise_variance=box.cost, loss=box.cost,
        n_samples=n_samples, axis=axis, continuous=cont,
    )  # fmt: skip


def instrument(est):
    """The record's excitation: the recorded one, else the rate loop's target (the sticks'
    rate set-point of a manoeuvre flown in ACRO, which the loop's noise does not reach)."""
    return est.r if est.r is not None else est.ref


def axis_box(est, params: Mapping[str, float], axis: str, rate_hz: float) -> GreyBox | None:
    """The grey box of ``axis`` fitted to a campaign's estimation record ``est``
    (:class:`~hexagcs.ident.preprocess.IdData` with its excitation or rate target), the
    known parts from the vehicle's ``params`` at ``rate_hz``; None where the record has
    no instrument or sweeps too little of the band."""
    known = KnownParts.from_params(params, axis, rate_hz)
    hold = est.hold_ts if est.hold_ts > 0 else 1.0 / rate_hz
    try:
        return fit_grey_box(est.u, est.y, instrument(est), est.fs, known, hold)
    except GreyBoxError:
        return None


def fit_axis(
    est, val, params: Mapping[str, float], axis: str, rate_hz: float
) -> tuple[Model, dict] | None:
    """:func:`axis_box` as an identified model validated on ``val`` like the others, with
    what it is (K, Td, the lags, which were fitted) and how it meets the measured response
    (:class:`FrfCheck`); None where there is no grey box."""
    box = axis_box(est, params, axis, rate_hz)
    return None if box is None else box_model(box, est, val, axis)


def box_model(box: GreyBox, est, val, axis: str) -> tuple[Model, dict]:
    """The fitted ``box`` as :func:`fit_axis` gives it: the model validated on ``val``,
    and what it is."""
    from hexagcs.ident.pipeline import evaluate

    model = evaluate(grey_box_model(box, est.Ts, axis, est.N), est, val)
    check = frf_check(box.response(2 * math.pi * box.frf.f), box.frf, box.hold_ts)
    info = {
        "K": box.gain,
        "Td_s": box.delay_s,
        "motor_tau_s": box.motor_tau_s,
        "damping": box.damping,
        "gyro_cutoff_hz": box.known.gyro_cutoff_hz,
        "fitted": list(box.fitted),
        "band_hz": list(check.band_hz),
        "phase_rms_deg": check.phase_rms_deg,
        "mag_rms_db": check.mag_rms_db,
    }
    return model, info


def record_noise(est, known: KnownParts) -> float:
    """The gyro's white noise (rad/s) a campaign record ``est`` carries: :func:`white_noise`
    of its logged rate's spectrum (``IdData.noise``, at the gyro's rate), 0 without one."""
    if getattr(est, "noise", None) is None:
        return 0.0
    f, psd = est.noise
    return white_noise(f, psd, known, known.rate_hz)


def noisy_design_axis(
    est, val, params: Mapping[str, float], axis: str, rate_hz: float, profile: Any,
    overshoot_max: float = math.inf, refined_max: float | None = None,
) -> tuple[Model, dict, NoisyVerification | None] | None:  # fmt: skip
    """:func:`fit_axis` with the scorer of the design's candidates: the grey box flown with
    the gyro noise ``est`` carries (:func:`record_noise`; :class:`NoisyVerification`, with
    the axis's ``overshoot_max`` and ``refined_max``), None where the record has no noise
    spectrum or the axis
    no bound. The noise is said in what the box is (``gyro_noise_rad_s``)."""
    box = axis_box(est, params, axis, rate_hz)
    if box is None:
        return None
    model, info = box_model(box, est, val, axis)
    noise = record_noise(est, box.known)
    info["gyro_noise_rad_s"] = noise
    noisy = noise > 0 and math.isfinite(overshoot_max)
    refined = overshoot_max if refined_max is None else refined_max
    scorer = (
        NoisyVerification(box, noise, axis, profile, overshoot_max, refined_max=refined)
        if noisy
        else None
    )
    return model, info, scorer


def model_frf_check(model: Model, est, rate_hz: float) -> FrfCheck | None:
    """How ``model``'s continuous form meets the excitation-instrument response of ``est``
    over the swept band (None without an excitation or a continuous form)."""
    r = instrument(est)
    if model.continuous is None or r is None:
        return None
    frf = swept_response(est.u, est.y, r, est.fs)
    if frf.f.size < 2:
        return None
    hold = est.hold_ts if est.hold_ts > 0 else 1.0 / rate_hz
    return frf_check(model.continuous(1j * 2 * math.pi * frf.f), frf, hold)


def flown_step(
    plant: ContinuousModel,
    params: Mapping[str, float],
    axis: str,
    t: ArrayLike,
    ref: ArrayLike,
    amplitude: float,
    smooth_hz: float | None = None,
    rate_hz: float = 250.0,
) -> dict[str, float]:
    """The rate step a flight's target ``ref`` (at times ``t``) gives on ``plant`` under
    the gains ``params`` the vehicle flew (PX4's RateControl at ``rate_hz``), measured as
    the verification measures the flight (:func:`hexagcs.tune.steps.step_from_record`,
    ``amplitude`` in rad/s, read through the flight's ``smooth_hz``)."""
    from hexagcs.autopilots.px4.controller import Px4Loop, PX4RateControl
    from hexagcs.tune.flown import simulate_reference
    from hexagcs.tune.steps import step_from_record

    flown = Px4Loop().flown_controller(params, axis)
    ctl = PX4RateControl(flown.gains, rate_hz=rate_hz)
    t = np.asarray(t, dtype=float)
    ref = np.asarray(ref, dtype=float)
    y = simulate_reference(plant, ctl, t, ref)
    return step_from_record(t, y, ref, amplitude=amplitude, smooth_hz=smooth_hz)


#: Lowest frequency (Hz) the gyro's white noise is read from in a logged rate: above the
#: rate loop's reach, where the logged rate is the noise through the gyro filter.
NOISE_FROM_HZ = datasets.NOISE_FROM_HZ
#: Noisy flights a prediction of a measured step draws.
NOISE_DRAWS = 24


def gyro_noise(t: ArrayLike, y: ArrayLike, known: KnownParts) -> float:
    """The gyro's white noise (rad/s RMS at the gyro's rate) a logged rate ``y`` carries:
    :func:`white_noise` of its spectrum (:func:`hexagcs.campaigns.datasets.rate_noise_spectrum`)
    from :data:`NOISE_FROM_HZ` on. 0 for a record too slow to tell."""
    t = np.asarray(t, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    f, p = datasets.rate_noise_spectrum(y, fs, NOISE_FROM_HZ)
    return white_noise(f, p, known, fs)


def white_noise(f: ArrayLike, psd: ArrayLike, known: KnownParts, fs: float) -> float:
    """The white gyro noise (rad/s RMS at the sample rate ``fs``) whose spectrum through
    PX4's gyro filter is ``psd`` (one-sided, (rad/s)²/Hz) at the frequencies ``f``: the
    median of psd/|H_g|² there (the rate loop moves nothing above :data:`NOISE_FROM_HZ`).
    0 without a spectrum."""
    f = np.asarray(f, dtype=float)
    psd = np.asarray(psd, dtype=float)
    if f.size == 0 or psd.shape != f.shape:
        return 0.0
    level = np.median(psd / np.abs(known.gyro_response(2 * math.pi * f)) ** 2)
    return float(math.sqrt(level * fs / 2.0)) if math.isfinite(level) and level > 0 else 0.0


def fly_noisy(
    box: GreyBox,
    controller,
    t: ArrayLike,
    ref: ArrayLike,
    noise: float,
    rng,
    sub: int = 5,
    draws: int = 1,
    tile: int = 1,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fly ``controller`` (:class:`~hexagcs.autopilots.px4.controller.PX4RateControl`) on
    the target ``ref`` (at ``t``, held) against the grey box with white gyro noise of
    ``noise`` rad/s on the true rate, before PX4's gyro filter, as SIH adds it: the
    controller runs every period on the filtered measurement and holds its output; the
    body is ZOH-stepped ``sub`` times a period. ``draws`` flights with independent noise
    are flown side by side, each ``tile`` times over (the same noise for ``tile`` loops
    whose gains differ: :class:`StackedGains`). Returns the loop's sample times, the
    filtered rate (what PX4 logs; ``(draws·tile, n)``, or ``(n,)`` for one) and the
    target."""
    ts = controller.ts
    body = box.body()
    h = ts / sub
    a, b, c, _ = signal.tf2ss(body.num, body.den)
    ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), h, method="zoh")
    bd, cd = bd.reshape(-1, 1), cd.ravel()
    steps = round(body.delay / h)
    fb, fa = signal.butter(2, box.known.gyro_cutoff_hz, fs=box.known.rate_hz)
    fb, fa = fb / fa[0], fa / fa[0]
    t = np.asarray(t, dtype=float)
    n = int(round((t[-1] - t[0]) / ts)) + 1
    tk = t[0] + np.arange(n) * ts
    target = np.interp(tk, t, np.asarray(ref, dtype=float))
    m = max(1, int(draws))
    noise_k = rng.normal(0.0, noise, (n, m)) if noise > 0 else np.zeros((n, m))
    if tile > 1:
        noise_k, m = np.tile(noise_k, (1, tile)), m * tile
    x = np.zeros((ad.shape[0], m))
    z1, z2 = np.zeros(m), np.zeros(m)  # the gyro filter's state (transposed form II)
    line = [np.zeros(m)] * steps
    measured = np.empty((n, m))
    controller.reset_many(m)
    for k in range(n):
        v = cd @ x + noise_k[k]
        y = fb[0] * v + z1
        z1 = fb[1] * v - fa[1] * y + z2
        z2 = fb[2] * v - fa[2] * y
        measured[k] = y
        u = controller.update_many(float(target[k]), y)
        for _ in range(sub):
            if steps:
                line.append(u)
                u = line.pop(0)
            x = ad @ x + bd * u
    out = measured.T
    return tk, (out[0] if m == 1 else out), target


def noisy_flown_step(
    box: GreyBox,
    params: Mapping[str, float],
    axis: str,
    t: ArrayLike,
    ref: ArrayLike,
    amplitude: float,
    smooth_hz: float | None,
    noise: float,
    draws: int = NOISE_DRAWS,
    seed: int = 0,
) -> dict[str, float]:
    """The rate step the verification would measure for the gains ``params`` on the grey
    box with the gyro's ``noise`` fed back: the median over ``draws`` noisy flights of the
    target ``ref`` of each figure :func:`hexagcs.tune.steps.step_from_record` gives (read
    through ``smooth_hz`` as the flight), and ``overshoot_p10``/``overshoot_p90``, the
    spread one flight may land in. Seeded: the same inputs give the same figures."""
    from hexagcs.autopilots.px4.controller import Px4Loop, PX4RateControl
    from hexagcs.tune.steps import step_from_record

    gains = Px4Loop().flown_controller(params, axis).gains
    rng = np.random.default_rng(seed)
    ctl = PX4RateControl(gains, rate_hz=box.known.rate_hz)
    tk, ys, r = fly_noisy(box, ctl, t, ref, noise, rng, draws=max(2, draws))
    rows = [
        step_from_record(tk, y, r, amplitude=amplitude, smooth_hz=smooth_hz)
        for y in ys[: max(1, draws)]
    ]
    out: dict[str, float] = {}
    for key in ("overshoot_pct", "rise_s"):
        vals = np.array([row.get(key, math.nan) for row in rows], dtype=float)
        out[key] = float(np.nanmedian(vals)) if np.any(np.isfinite(vals)) else math.nan
        if key == "overshoot_pct" and np.any(np.isfinite(vals)):
            out["overshoot_p10"] = float(np.nanpercentile(vals, 10))
            out["overshoot_p90"] = float(np.nanpercentile(vals, 90))
    out["noise_rad_s"] = noise
    return out


#: Noisy flights each candidate design is scored on (:class:`NoisyVerification`): fewer
#: than a prediction's :data:`NOISE_DRAWS`, the median moves by a point or two.
DESIGN_DRAWS = 16


@dataclass(frozen=True)
class NoisyVerification:
    """The verification's rate step as it would measure a candidate design on the grey box
    ``box`` with the gyro's white ``noise`` (rad/s) fed back: what PX4's design scores its
    candidates by (:func:`hexagcs.tune.design.tune_axis`'s ``predictor``).

    It flies the step as the verification does: 20°/s held the profile's time, again
    larger where the rate's noise above the design's cut-off is over 5 % of it
    (:func:`hexagcs.tune.steps.louder_step`), read through that cut-off where the noise is
    over 2 % (:func:`hexagcs.tune.steps.smoothing_for`, from the design's own rise);
    ``overshoot_max``: the overshoot (%) the axis's pole pair may promise so measured;
    ``refined_max``: the one the gains refined around it keep (:meth:`refine`; default
    ``overshoot_max``)."""

    box: GreyBox
    noise: float
    axis: str
    profile: Any
    overshoot_max: float = math.inf
    draws: int = DESIGN_DRAWS
    refined_max: float | None = None
    seed: int = 0

    def step(self, controller, rate_deg_s: float) -> tuple[NDArray, NDArray, NDArray, float]:
        """``draws`` noisy flights of a ``rate_deg_s`` step under ``controller``'s gains:
        (times, rates ``(draws, n)``, target, amplitude rad/s)."""
        from hexagcs.autopilots.px4.controller import PX4RateControl
        from hexagcs.tune.steps import step_hold_s

        amp = math.radians(rate_deg_s)
        ts = 1.0 / self.box.known.rate_hz
        before, after = 0.1, 0.5
        hold = step_hold_s(self.profile, self.axis, rate_deg_s)
        t = np.arange(int(round((before + hold + after) / ts)) + 1) * ts
        ref = np.where((t >= before) & (t < before + hold), amp, 0.0)
        ctl = PX4RateControl(controller.gains, rate_hz=self.box.known.rate_hz)
        rng = np.random.default_rng(self.seed)
        tk, ys, r = fly_noisy(self.box, ctl, t, ref, self.noise, rng, draws=max(2, self.draws))
        return tk, ys, r, amp

    @property
    def refined_bound(self) -> float:
        """The overshoot (%) the refined gains keep: ``refined_max``, else ``overshoot_max``."""
        return self.overshoot_max if self.refined_max is None else self.refined_max

    def tracking(self, controller) -> float:
        """The tracking RMS (deg/s) the verification would measure for ``controller``'s
        gains: the median over the draws of the RMS of the rate minus its target over its
        20°/s step (held the profile's time) and its doublet (±20°/s, each
        :data:`~hexagcs.tune.steps.DOUBLET_PULSE_S`), flown as one target."""
        return float(self.tracking_many([controller.gains], controller.rate_hz)[0])

    def tracking_many(self, gains: list, rate_hz: float) -> NDArray[np.float64]:
        """:meth:`tracking` for each of ``gains`` (sharing the integrator limit and the
        D-term filter), flown side by side on the same noise draws."""
        from hexagcs.autopilots.px4.controller import PX4RateControl
        from hexagcs.tune.steps import DOUBLET_PULSE_S, STEP_DEG_S, step_hold_s

        amp = math.radians(STEP_DEG_S)
        ts = 1.0 / self.box.known.rate_hz
        hold = step_hold_s(self.profile, self.axis, STEP_DEG_S)
        parts = [(0.1, 0.0), (hold, amp), (0.3, 0.0), (DOUBLET_PULSE_S, amp),
                 (DOUBLET_PULSE_S, -amp), (0.4, 0.0)]  # fmt: skip
        ref = np.concatenate([np.full(int(round(d / ts)), v) for d, v in parts])
        t = np.arange(ref.size) * ts
        draws = max(2, self.draws)
        ctl = PX4RateControl(StackedGains.of(gains, draws), rate_hz=rate_hz)
        rng = np.random.default_rng(self.seed)
        _, ys, r = fly_noisy(self.box, ctl, t, ref, self.noise, rng, draws=draws,
                             tile=len(gains))  # fmt: skip
        rms = np.sqrt(np.mean(np.degrees(ys - r) ** 2, axis=1))
        return np.median(rms.reshape(len(gains), draws), axis=1)

    def refine(self, design, controller, plant) -> tuple[Any, dict[str, float]] | None:
        """The gains around the placed design's (``controller``'s, PX4's RateControl) the
        verification would measure tracking best while its step keeps ``refined_max``:
        of the candidates (:func:`refine_candidates`) whose loop as flown on ``plant``
        keeps the placed loop's phase margin (at most the design's 50°) and
        :data:`REFINE_GM_DB`, the :data:`REFINE_SCORED` predicted to track best
        (:meth:`tracking`) have their step predicted (:meth:`__call__`); of those within
        the bound, tracking within :data:`REFINE_TRACK_SHARE` of the best, the one with the
        largest KI is taken; none within it, the one predicted to overshoot least. Returns (controller, its prediction with ``track_rms_dps``), or
        None where no candidate keeps the margins."""
        from hexagcs.autopilots.px4.controller import PX4RateControl
        from hexagcs.tune.controllers.base import flown_loop_response
        from hexagcs.tune.margins import frequency_grid, margins_from_response

        omega = frequency_grid(design)

        def margins(ctl):
            om, resp = flown_loop_response(plant, ctl, omega)
            return margins_from_response(resp, om)

        base = margins(controller)
        pm_min = min(50.0, base.pm_deg)
        gm_min = min(REFINE_GM_DB, base.gm_db)
        ctls = []
        for gains in refine_candidates(controller.gains):
            ctl = PX4RateControl(gains, rate_hz=controller.rate_hz, out_max=controller.out_max)
            mg = margins(ctl)
            if mg.pm_deg >= pm_min and mg.gm_db >= gm_min:
                ctls.append(ctl)
        if not ctls:
            return None
        rms = self.tracking_many([c.gains for c in ctls], controller.rate_hz)
        kept = sorted(zip(rms.tolist(), ctls, strict=True), key=lambda x: x[0])
        scored = kept[:REFINE_SCORED]
        if all(ctl.gains != controller.gains for _, ctl in scored):
            scored.append((self.tracking(controller), controller))  # the placed one
        within, least = [], None
        for rms, ctl in scored:
            if within and rms > (1 + REFINE_TRACK_SHARE) * within[0][1]["track_rms_dps"]:
                break  # tracking worse than the share allows: none further is taken
            pred = {**self(design, ctl), "track_rms_dps": rms}
            if pred["overshoot_pct"] <= self.refined_bound:
                within.append((ctl, pred))
            elif least is None or pred["overshoot_pct"] < least[1]["overshoot_pct"]:
                least = (ctl, pred)
        if not within:
            return least
        # Of those tracking within REFINE_TRACK_SHARE of the best, the strongest integrator:
        # what holds a steady torque (a centre of mass off the middle) is kept where the
        # tracking does not pay for it.
        top = min(p["track_rms_dps"] for _, p in within)
        near = [x for x in within if x[1]["track_rms_dps"] <= (1 + REFINE_TRACK_SHARE) * top]
        return max(near, key=lambda x: x[0].gains.k * x[0].gains.i)

    def __call__(self, design, controller) -> dict[str, float]:
        """The step the verification would measure for ``controller`` (the design's
        :class:`~hexagcs.autopilots.px4.controller.PX4RateControl`; ``design`` the
        :class:`~hexagcs.tune.dominant_poles.DominantPoleDesign` it flies): the median
        ``overshoot_pct`` and ``rise_s`` over the draws, ``overshoot_p10``/``_p90``, the step
        flown (``step_deg_s``), the cut-off (``smoothed_hz``, 0 for none) and the noise."""
        from hexagcs.tune.analysis import designed_step_metrics
        from hexagcs.tune.steps import (
            SMOOTH_SHARE,
            STEP_DEG_S,
            louder_step,
            rate_noise,
            smoothing_for,
            step_from_record,
        )

        cutoff = smoothing_for(designed_step_metrics(design).rise_s, design.lam)
        rate = STEP_DEG_S
        tk, ys, r, amp = self.step(controller, rate)

        def share(rates) -> float:
            if not cutoff:
                return 0.0
            return float(np.median([rate_noise(tk, y, cutoff) for y in rates])) / amp

        noise_share = share(ys)
        bigger = louder_step({"noise_pct": 100.0 * noise_share, "step_deg_s": rate})
        if bigger is not None:
            rate = bigger
            tk, ys, r, amp = self.step(controller, rate)
            noise_share = share(ys)
        smooth = cutoff if noise_share > SMOOTH_SHARE else None
        rows = [step_from_record(tk, y, r, amplitude=amp, smooth_hz=smooth) for y in ys]
        out: dict[str, float] = {}
        for key in ("overshoot_pct", "rise_s"):
            vals = np.array([row.get(key, math.nan) for row in rows], dtype=float)
            out[key] = float(np.nanmedian(vals)) if np.any(np.isfinite(vals)) else math.nan
        os_vals = np.array([row.get("overshoot_pct", math.nan) for row in rows], dtype=float)
        if np.any(np.isfinite(os_vals)):
            out["overshoot_p10"] = float(np.nanpercentile(os_vals, 10))
            out["overshoot_p90"] = float(np.nanpercentile(os_vals, 90))
        out.update(step_deg_s=rate, smoothed_hz=float(smooth or 0.0), noise_rad_s=self.noise)
        return out
