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

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, signal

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
    from hexagcs.ident.pipeline import evaluate

    box = axis_box(est, params, axis, rate_hz)
    if box is None:
        return None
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
NOISE_FROM_HZ = 50.0
#: Noisy flights a prediction of a measured step draws.
NOISE_DRAWS = 24


def gyro_noise(t: ArrayLike, y: ArrayLike, known: KnownParts) -> float:
    """The gyro's white noise (rad/s RMS at the gyro's rate) a logged rate ``y`` carries:
    the median of its spectrum over |H_g|² from :data:`NOISE_FROM_HZ` to 0.45 of the
    sample rate (the rate loop moves nothing there). 0 for a record too slow to tell."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    if 0.45 * fs <= NOISE_FROM_HZ or y.size < 64:
        return 0.0
    f, p = signal.welch(y - y.mean(), fs=fs, nperseg=min(y.size, 128))
    sel = (f >= NOISE_FROM_HZ) & (f <= 0.45 * fs)
    level = np.median(p[sel] / np.abs(known.gyro_response(2 * math.pi * f[sel])) ** 2)
    return float(math.sqrt(level * fs / 2.0))


def fly_noisy(
    box: GreyBox, controller, t: ArrayLike, ref: ArrayLike, noise: float, rng, sub: int = 5
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fly ``controller`` on the target ``ref`` (at ``t``, held) against the grey box with
    white gyro noise of ``noise`` rad/s on the true rate, before PX4's gyro filter, as SIH
    adds it: the controller runs every period on the filtered measurement and holds its
    output; the body is ZOH-stepped ``sub`` times a period. Returns the loop's sample
    times, the filtered rate (what PX4 logs) and the target."""
    ts = controller.ts
    body = box.body()
    h = ts / sub
    a, b, c, _ = signal.tf2ss(body.num, body.den)
    ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), h, method="zoh")
    bd, cd = bd.ravel(), cd.ravel()
    steps = round(body.delay / h)
    fb, fa = signal.butter(2, box.known.gyro_cutoff_hz, fs=box.known.rate_hz)
    zi = np.zeros(2)
    t = np.asarray(t, dtype=float)
    n = int(round((t[-1] - t[0]) / ts)) + 1
    tk = t[0] + np.arange(n) * ts
    target = np.interp(tk, t, np.asarray(ref, dtype=float))
    noise_k = rng.normal(0.0, noise, n) if noise > 0 else np.zeros(n)
    x = np.zeros(ad.shape[0])
    line = [0.0] * steps
    measured = np.empty(n)
    controller.reset(0.0, 0.0)
    for k in range(n):
        y, zi = signal.lfilter(fb, fa, [float(cd @ x) + noise_k[k]], zi=zi)
        measured[k] = y[0]
        u = controller.update(float(target[k]), float(y[0]))
        for _ in range(sub):
            if steps:
                line.append(u)
                u_in = line.pop(0)
            else:
                u_in = u
            x = ad @ x + bd * u_in
    return tk, measured, target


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
    rows = []
    for _ in range(max(1, draws)):
        ctl = PX4RateControl(gains, rate_hz=box.known.rate_hz)
        tk, y, r = fly_noisy(box, ctl, t, ref, noise, rng)
        rows.append(step_from_record(tk, y, r, amplitude=amplitude, smooth_hz=smooth_hz))
    out: dict[str, float] = {}
    for key in ("overshoot_pct", "rise_s"):
        vals = np.array([row.get(key, math.nan) for row in rows], dtype=float)
        out[key] = float(np.nanmedian(vals)) if np.any(np.isfinite(vals)) else math.nan
        if key == "overshoot_pct" and np.any(np.isfinite(vals)):
            out["overshoot_p10"] = float(np.nanpercentile(vals, 10))
            out["overshoot_p90"] = float(np.nanpercentile(vals, 90))
    out["noise_rad_s"] = noise
    return out
