"""The rate plant across the flight envelope: gain, bandwidth and delay per operating point.

Each operating point (a hover throttle set by the payload, a battery voltage, …) is one
estimation record per axis. Its plant is identified as the process model MATLAB calls
``P1DI``,

    G(s) = K / (s·(1 + T_p s)) · e^(−T_d s)

the integrator of the rigid body behind the propulsion's lag (the thesis's rate dynamics,
§3.3, with the weak rotational damping a_R/I neglected): K is the plant's gain (the
angular acceleration per unit of the controller's output, (rad/s²)/%), 1/(2π T_p) its
bandwidth (the motors' pole, Hz) and T_d its delay (the propulsion delay of §7.2, the
gyro filter's and the sampling's lag together). K/T_p is the gain above the motors' pole,
G ≈ K/(T_p s²), where a rate loop crosses over ((rad/s³)/%): what a gain schedule must
hold constant, and what short records give best (its change from point to point came
within 6 % of the truth's where K's came within 12 %). Where the simulator's exact model is known
(hexa-sitl's, per point), the same form is fitted to its frequency response over the
identification band, so that the two compare parameter for parameter.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import optimize

from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import ContinuousModel
from hexagcs.ident.preprocess import IdData

#: The process model the envelope identifies (module doc).
PLANT_TYPE = "P1DI"
#: The band the envelope's plants are fitted and compared over by default (Hz): inside
#: the 0.3-4 Hz chirps of missions/envelope_sim.toml, where the halves of a 12 s record
#: keep a coherence of 0.99 (over 0.3-4 Hz 0.93-0.98, and the gain changes scattered
#: twice as far from the truth's).
BAND_HZ = (0.4, 3.0)


@dataclass(frozen=True)
class PlantFigures:
    """Gain K ((rad/s²) per unit of the controller output), bandwidth (Hz), delay (s), and
    the gain above the motors' pole K/T_p ((rad/s³) per unit)."""

    gain: float
    bandwidth_hz: float
    delay_s: float
    hf_gain: float = float("nan")

    def to_dict(self) -> dict[str, float]:
        return {k: float(f"{v:.5g}") for k, v in asdict(self).items()}


def p1di_response(k: float, tp: float, td: float, w: np.ndarray) -> np.ndarray:
    """K/(jω(1 + jωT_p))·e^(−jωT_d) at ``w`` (rad/s)."""
    s = 1j * np.asarray(w, dtype=float)
    return k / (s * (1.0 + tp * s)) * np.exp(-s * td)


def figures_from_params(k: float, tp: float, td: float) -> PlantFigures:
    """The figures of a P1DI model's K, T_p and T_d."""
    tp = max(float(tp), 1e-9)
    return PlantFigures(float(k), float(1.0 / (2.0 * np.pi * tp)), float(td), float(k) / tp)


def fit_p1di(w: np.ndarray, h: np.ndarray, weight: np.ndarray | None = None) -> PlantFigures:
    """The P1DI closest to the response ``h`` at ``w`` (rad/s): log-magnitude and phase
    errors, each sample weighted by ``weight`` (e.g. the coherence; default 1)."""
    wt = np.ones(w.size) if weight is None else np.sqrt(np.clip(weight, 0.0, 1.0))

    def resid(z: np.ndarray) -> np.ndarray:
        m = p1di_response(np.exp(z[0]), np.exp(z[1]), z[2], w)
        r = np.log(m / h)  # real: log-magnitude ratio, imag: phase error (rad)
        return np.concatenate([wt * r.real, wt * np.angle(np.exp(1j * r.imag))])

    k0 = float(np.median(np.abs(h) * w))
    best = None
    for tp0 in (0.05, 0.2, 0.5):  # the phase has local minima in T_p against T_d
        res = optimize.least_squares(
            resid, [np.log(k0), np.log(tp0), 0.01], bounds=([-30, -9, 0.0], [30, 3, 0.5])
        )
        if best is None or res.cost < best.cost:
            best = res
    return figures_from_params(np.exp(best.x[0]), np.exp(best.x[1]), best.x[2])


def _band_grid(band_hz: tuple[float, float], n: int) -> np.ndarray:
    lo, hi = band_hz
    if not 0 < lo < hi:
        raise IdentError(f"envelope: band must satisfy 0 < low < high, got {band_hz}")
    return 2 * np.pi * np.geomspace(lo, hi, n)


def truth_figures(truth: ContinuousModel, band_hz: tuple[float, float], n: int = 80):
    """The P1DI closest to ``truth`` over ``band_hz`` (:func:`fit_p1di`).

    The exact model's poles and zeros (drag, flapping, gyro filter) fold into the three
    parameters the identified model has, over the band the experiment excites.
    """
    w = _band_grid(band_hz, n)
    h = truth.freqresp(w)
    if not np.all(np.isfinite(h)) or np.any(h == 0):
        raise IdentError("envelope: the truth's response is not finite over the band")
    return fit_p1di(w, h)


def measured_response(data: IdData, band_hz: tuple[float, float]):
    """The plant's frequency response from a record with its excitation: S(r, y)/S(r, u).

    With the excitation r as instrument the closed loop's feedback of the sensor noise
    drops out of the cross spectra (the noise is uncorrelated with r), where a fit of y
    on u is biased by it. Welch's method over halves of the record; returns the
    frequencies (rad/s) in ``band_hz``, the response and the coherence of r and y.
    """
    from scipy import signal as sps

    if data.r is None:
        raise IdentError(f"{data.name}: no excitation column: the envelope needs one")
    fs = data.fs
    n = data.N
    nper = max(32, n // 2)
    r = data.r - np.mean(data.r)
    _, s_ru = sps.csd(r, data.u - np.mean(data.u), fs=fs, nperseg=nper)
    f, s_ry = sps.csd(r, data.y - np.mean(data.y), fs=fs, nperseg=nper)
    _, coh = sps.coherence(r, data.y, fs=fs, nperseg=nper)
    lo, hi = band_hz
    on = (f >= lo) & (f <= hi) & (np.abs(s_ru) > 0)
    if np.count_nonzero(on) < 4:
        raise IdentError(
            f"{data.name}: {np.count_nonzero(on)} frequencies in {lo:g}-{hi:g} Hz; "
            "a longer record or a wider band"
        )
    return 2 * np.pi * f[on], s_ry[on] / s_ru[on], coh[on]


def identify_point(
    est: IdData,
    val: IdData | None = None,
    truth: ContinuousModel | None = None,
    band_hz: tuple[float, float] = BAND_HZ,
) -> tuple[PlantFigures, dict]:
    """Identify one point's plant as a P1DI; returns its figures and the fit's summary.

    The P1DI is fitted to the measured response (:func:`measured_response`) of the
    estimation record and, where it has an excitation too, the validation record's,
    coherence-weighted. The summary: the fit's RMS error against the measured response
    (dB, deg), the mean coherence and, with a truth, the model's errors against it over
    ``band_hz``.
    """
    parts = [measured_response(est, band_hz)]
    if val is not None and val.r is not None:
        try:
            parts.append(measured_response(val, band_hz))
        except IdentError:
            pass  # a doublet too short for the band: the chirp alone
    w = np.concatenate([p[0] for p in parts])
    h = np.concatenate([p[1] for p in parts])
    coh = np.concatenate([p[2] for p in parts])
    figs = fit_p1di(w, h, coh)
    ratio = p1di_response(figs.gain, 1 / (2 * np.pi * figs.bandwidth_hz), figs.delay_s, w) / h
    summary = {
        "frf_mag_rms_db": round(float(np.sqrt(np.mean((20 * np.log10(np.abs(ratio))) ** 2))), 3),
        "frf_phase_rms_deg": round(float(np.degrees(np.sqrt(np.mean(np.angle(ratio) ** 2)))), 2),
        "coherence": round(float(np.mean(coh)), 3),
        "band_hz": list(band_hz),
    }
    if truth is not None:
        wt = _band_grid(band_hz, 80)
        tp = 1 / (2 * np.pi * figs.bandwidth_hz)
        r = p1di_response(figs.gain, tp, figs.delay_s, wt) / truth.freqresp(wt)
        summary["truth_mag_rms_db"] = round(
            float(np.sqrt(np.mean((20 * np.log10(np.abs(r))) ** 2))), 3
        )
        summary["truth_phase_rms_deg"] = round(
            float(np.degrees(np.sqrt(np.mean(np.angle(r) ** 2)))), 2
        )
    return figs, summary


def loop_crossover(d: np.ndarray, u: np.ndarray, fs: float, band_hz: tuple[float, float]):
    """The rate loop's crossover (Hz) and phase margin (deg) measured in flight.

    ``d`` is the excitation added at the controller's output, ``u`` the output with it
    (the plant's input): with u_c = u − d the controller's part, the loop is
    L = −S(d, u_c)/S(d, u) from the cross spectra (d is uncorrelated with the noise), and
    the crossover is where |L| first falls through 1 in ``band_hz``. Returns
    ``(None, None)`` where it does not cross there.
    """
    from scipy import signal as sps

    nper = min(1024, d.size)
    f, s_du = sps.csd(d, u, fs=fs, nperseg=nper)
    _, s_dc = sps.csd(d, u - d, fs=fs, nperseg=nper)
    on = (f >= band_hz[0]) & (f <= band_hz[1]) & (np.abs(s_du) > 0)
    f, loop = f[on], -s_dc[on] / s_du[on]
    mag = np.abs(loop)
    cross = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    if not cross.size:
        return None, None
    i = cross[0]
    x = np.log(mag[i : i + 2])
    fc = float(np.exp(np.interp(0.0, -x, np.log(f[i : i + 2]))))
    return fc, 180.0 + float(np.degrees(np.angle(loop[i])))


def relative_change(values: dict[str, float], ref: str) -> dict[str, float]:
    """Each point's value over the reference point's, minus 1."""
    base = values[ref]
    return {p: float(v / base - 1.0) for p, v in values.items()}


def _num(x) -> float | None:
    return round(float(x), 3) if isinstance(x, (int, float)) and np.isfinite(x) else None
