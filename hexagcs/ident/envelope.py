"""The rate plant across the flight envelope: gain, bandwidth and delay per operating point.

Each operating point (a hover throttle set by the payload, a battery voltage, …) is one
estimation record per axis. Its plant is identified as the process model MATLAB calls
``P1DI``,

    G(s) = K / (s·(1 + T_p s)) · e^(−T_d s)

the integrator of the rigid body behind the propulsion's lag (the thesis's rate dynamics,
§3.3, with the weak rotational damping a_R/I neglected): K is the plant's gain (the
angular acceleration per unit of the controller's output, (rad/s²)/%), 1/(2π T_p) its
bandwidth (the motors' pole, Hz) and T_d its delay (the propulsion delay of §7.2, the
gyro filter's and the sampling's lag together). Where the simulator's exact model is known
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


@dataclass(frozen=True)
class PlantFigures:
    """Gain K ((rad/s²) per unit of the controller output), bandwidth (Hz), delay (s)."""

    gain: float
    bandwidth_hz: float
    delay_s: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(f"{v:.5g}") for k, v in asdict(self).items()}


def p1di_response(k: float, tp: float, td: float, w: np.ndarray) -> np.ndarray:
    """K/(jω(1 + jωT_p))·e^(−jωT_d) at ``w`` (rad/s)."""
    s = 1j * np.asarray(w, dtype=float)
    return k / (s * (1.0 + tp * s)) * np.exp(-s * td)


def figures_from_params(k: float, tp: float, td: float) -> PlantFigures:
    """The figures of a P1DI model's K, T_p and T_d."""
    return PlantFigures(float(k), float(1.0 / (2.0 * np.pi * max(tp, 1e-9))), float(td))


def truth_figures(truth: ContinuousModel, band_hz: tuple[float, float], n: int = 80):
    """The P1DI closest to ``truth`` over ``band_hz``: log-magnitude and phase errors.

    The exact model's poles and zeros (drag, flapping, gyro filter) fold into the three
    parameters the identified model has, over the band the experiment excites.
    """
    lo, hi = band_hz
    if not 0 < lo < hi:
        raise IdentError(f"envelope: band must satisfy 0 < low < high, got {band_hz}")
    w = 2 * np.pi * np.geomspace(lo, hi, n)
    h = truth.freqresp(w)
    if not np.all(np.isfinite(h)) or np.any(h == 0):
        raise IdentError("envelope: the truth's response is not finite over the band")

    def resid(z: np.ndarray) -> np.ndarray:
        m = p1di_response(np.exp(z[0]), np.exp(z[1]), z[2], w)
        r = np.log(m / h)  # real: log-magnitude ratio, imag: phase error (rad)
        return np.concatenate([r.real, np.angle(np.exp(1j * r.imag))])

    k0 = float(np.median(np.abs(h) * w))
    res = optimize.least_squares(
        resid, [np.log(k0), np.log(0.05), 0.01], bounds=([-30, -9, 0.0], [30, 3, 0.5])
    )
    return figures_from_params(np.exp(res.x[0]), np.exp(res.x[1]), res.x[2])


#: The band the envelope's plants are fitted and compared over by default (Hz): the
#: chirps of missions/envelope_sim.toml.
BAND_HZ = (0.3, 4.0)


def identify_point(
    est: IdData,
    val: IdData | None = None,
    truth: ContinuousModel | None = None,
    band_hz: tuple[float, float] = BAND_HZ,
) -> tuple[PlantFigures, dict]:
    """Identify one point's plant as a P1DI; returns its figures and the fit's summary.

    The summary: the validation simulation fit (%) and, with a truth, the model's
    magnitude and phase errors against it over ``band_hz``.
    """
    from hexagcs.ident.pipeline import identify

    res = identify(est, "process", PLANT_TYPE, validation=val, truth=truth, band_hz=band_hz)
    m = res.best
    names = list(m.param_names)
    k, tp, td = (float(m.params[names.index(x)]) for x in ("K", "Tp1", "Td"))
    summary = {"fit_sim_pct": _num(getattr(m, "fit_sim", None)), "band_hz": list(res.band_hz)}
    cmp = res.truth.get(m.name)
    if cmp is not None:
        summary.update({k_: round(v, 3) for k_, v in cmp.summary().items()})
    return figures_from_params(k, tp, td), summary


def relative_change(values: dict[str, float], ref: str) -> dict[str, float]:
    """Each point's value over the reference point's, minus 1."""
    base = values[ref]
    return {p: float(v / base - 1.0) for p, v in values.items()}


def _num(x) -> float | None:
    return round(float(x), 3) if isinstance(x, (int, float)) and np.isfinite(x) else None
