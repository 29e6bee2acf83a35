"""Low-order plants for dominant pole placement, fitted to a better model's response.

Dominant pole placement (§6.1) asks that every closed-loop pole but λ, λ̄ lie left of
s = −mα and that no zero lie near λ. A high-order identified model (a frequency-domain
fit of fourth order, say) may describe slow poles and zeros around 1 rad/s that no PID can
move left of −mα, so it has no feasible design, although it is the model that explains
the data. The thesis designed on low-order models (second-order ARX and process models
with a delay, §5.3 and Table 5.6); here such a model is fitted to the best model's
frequency response over the band where the loop crosses over and the dominant poles lie,
so the design keeps what the best model knows there and leaves out what a PID cannot
place anyway. The checks still fly the design against the full model.

Balanced truncation (python-control's ``balred``) needs slycot and a stable model; the
identified rate plants are often unstable (a slow pendulum-like pair), so the reduction
here is a weighted least-squares fit of the response, log-magnitude and phase alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from hexagcs.tune.plant import Plant

#: Reduced structures tried, simplest first: (poles, zeros), each with a delay. A first-
#: order lag with a delay is the thesis's process model P1D; two poles with or without a
#: zero cover a motor lag behind the body's.
ORDERS = ((1, 0), (2, 0), (2, 1))
#: Points of the frequency grid of a fit.
N_FREQ = 120
#: Largest error (dB, degrees) over the band with which a reduction counts as faithful:
#: the thesis's own identification reached a few dB against its data; beyond this the
#: reduced model is another plant.
MAX_ERR_DB = 2.0
MAX_ERR_DEG = 10.0
#: Rounds of Lawson's reweighting that take a least-squares reduction towards the least
#: largest error over its band (:func:`_minimax`).
MINIMAX_ROUNDS = 20
#: The reweighting stops early when its last MINIMAX_STALL rounds took less than
#: MINIMAX_GAIN off the largest error: on hexa-sitl's reductions the rounds after that moved
#: it by hundredths of a degree.
MINIMAX_STALL = 3
MINIMAX_GAIN = 0.01


@dataclass(frozen=True)
class Reduction:
    """A low-order plant fitted to a model's frequency response.

    Attributes
    ----------
    plant : Plant
        The reduced model.
    order : tuple of int
        (poles, zeros) of the reduced model (besides its delay).
    band : tuple of float
        The band (rad/s) it was fitted over.
    mag_err_db, phase_err_deg : float
        Largest magnitude and phase error over that band against the model reduced.
    """

    plant: Plant
    order: tuple[int, int]
    band: tuple[float, float]
    mag_err_db: float
    phase_err_deg: float
    x: tuple[float, ...] = ()

    @property
    def label(self) -> str:
        """E.g. ``"2 poles, 1 zero, delay"``."""
        p, z = self.order
        return f"{p} pole{'s' * (p != 1)}, {z} zero{'s' * (z != 1)}, delay"

    @property
    def faithful(self) -> bool:
        """Whether the errors stay within :data:`MAX_ERR_DB` and :data:`MAX_ERR_DEG`."""
        return self.mag_err_db <= MAX_ERR_DB and self.phase_err_deg <= MAX_ERR_DEG

    def as_dict(self) -> dict:
        """The JSON form (the plant as ``{"num", "den", "delay"}``)."""
        return {
            "order": {"poles": self.order[0], "zeros": self.order[1]},
            "band_rad_s": list(self.band),
            "error_vs_identified": {
                "max_mag_err_db": self.mag_err_db,
                "max_phase_err_deg": self.phase_err_deg,
            },
            "plant": self.plant.to_dict(),
        }


def response_error(
    plant: Plant, reference: Plant | np.ndarray, w: np.ndarray
) -> tuple[float, float]:
    """Largest |20·log10|G/G_ref|| (dB) and |arg(G/G_ref)| (degrees) over ``w`` (rad/s);
    ``reference`` is a plant or its response at ``w``."""
    ref = reference.freqresp(w) if isinstance(reference, Plant) else np.asarray(reference)
    ratio = plant.freqresp(w) / ref
    return (
        float(np.max(np.abs(20.0 * np.log10(np.abs(ratio))))),
        float(np.max(np.abs(np.degrees(np.angle(ratio))))),
    )


def _build(x: np.ndarray, poles: int, zeros: int) -> Plant:
    """Plant K·(1 + s/z)…/((1 + s/p)…)·e^(−Td s) from x = (K, ln p…, ln z…, ln Td)."""
    k = x[0]
    den = np.array([1.0])
    for lp in x[1 : 1 + poles]:
        den = np.polymul(den, [math.exp(-lp), 1.0])
    num = np.array([k])
    for lz in x[1 + poles : 1 + poles + zeros]:
        num = np.polymul(num, [math.exp(-lz), 1.0])
    return Plant(tuple(num), tuple(den), math.exp(x[-1]))


def _response(x: np.ndarray, poles: int, zeros: int, w: np.ndarray) -> np.ndarray:
    """The response of :func:`_build`'s plant at ``w``, without building it."""
    s = 1j * w
    g = x[0] * np.exp(-math.exp(x[-1]) * s)
    for lp in x[1 : 1 + poles]:
        g = g / (1.0 + s * math.exp(-lp))
    for lz in x[1 + poles : 1 + poles + zeros]:
        g = g * (1.0 + s * math.exp(-lz))
    return g


def _residual(x, poles, zeros, w, h, weight):
    ratio = _response(x, poles, zeros, w) / h
    # nepers and radians: magnitude and phase weigh alike
    return np.concatenate([weight * np.log(np.abs(ratio)), weight * np.angle(ratio)])


def _jacobian(x, poles, zeros, w, h, weight):
    """The residual's derivatives in closed form: d ln G/dK = 1/K, d ln G/d ln p =
    s/p/(1 + s/p), d ln G/d ln z = −s/z/(1 + s/z), d ln G/d ln Td = −Td·s, whose real and
    imaginary parts are those of the magnitude (nepers) and phase residuals. Finite
    differences took half of a reduction's time and a step per parameter."""
    s = 1j * w
    cols = [np.full(w.shape, 1.0 / x[0], dtype=complex)]
    for lp in x[1 : 1 + poles]:
        sp = s * math.exp(-lp)
        cols.append(sp / (1.0 + sp))
    for lz in x[1 + poles : 1 + poles + zeros]:
        sz = s * math.exp(-lz)
        cols.append(-sz / (1.0 + sz))
    cols.append(-math.exp(x[-1]) * s)
    d = np.stack(cols, axis=1) * weight[:, None]
    return np.concatenate([d.real, d.imag])


def fit_low_order(
    model: Plant,
    band: tuple[float, float],
    poles: int,
    zeros: int,
    start: np.ndarray | None = None,
) -> Reduction | None:
    """The plant of ``poles`` real poles, ``zeros`` real zeros (left half plane) and a
    delay whose response is nearest ``model``'s over ``band`` (rad/s), log-spaced, every
    decade weighted alike; None when no fit converges to finite numbers. ``start``: a
    starting point (K, ln p…, ln z…, ln Td) besides the built-in ones."""
    lo, hi = band
    w = np.geomspace(lo, hi, N_FREQ)
    h = model.freqresp(w)
    if not np.all(np.isfinite(h)) or np.any(h == 0):
        return None
    weight = np.ones_like(w)
    wc = math.sqrt(lo * hi)
    hc = model.freqresp(np.array([wc]))[0]
    best = None
    td0 = max(model.delay, 1e-3)
    starts = [] if start is None else [np.asarray(start, dtype=float)]
    # Starting points: each pole at, below or above the band's middle; the gain matching
    # the model's response there (both signs tried by the phase of hc).
    for start in (0.3, 1.0, 3.0):
        p0 = [math.log(wc * start * (3.0**i)) for i in range(poles)]
        z0 = [math.log(wc * start)] * zeros
        gc = _response(np.array([1.0, *p0, *z0, math.log(td0)]), poles, zeros, np.array([wc]))[0]
        k0 = abs(hc) / abs(gc) * (1.0 if math.cos(np.angle(hc / gc)) >= 0 else -1.0)
        starts.append(np.array([k0, *p0, *z0, math.log(td0)]))
    for x0 in starts:
        sol = _solve(x0, poles, zeros, w, h, weight, 400)
        if sol is not None and (best is None or sol.cost < best.cost):
            best = sol
    if best is None:
        return None
    x = _minimax(best.x, poles, zeros, w, h)
    plant = _build(x, poles, zeros)
    mag, ph = response_error(plant, h, w)
    return Reduction(plant, (poles, zeros), (float(lo), float(hi)), mag, ph, tuple(x))


def _solve(x0, poles, zeros, w, h, weight, max_nfev):
    """The weighted least-squares fit from ``x0``, or None where it fails or leaves non-finite
    numbers."""
    try:
        sol = least_squares(
            _residual, x0, jac=_jacobian, args=(poles, zeros, w, h, weight), max_nfev=max_nfev
        )
    except (ValueError, FloatingPointError, OverflowError):
        return None
    return sol if np.all(np.isfinite(sol.x)) else None


def _max_error(x: np.ndarray, poles: int, zeros: int, w: np.ndarray, h: np.ndarray) -> float:
    """The largest |ln(G/G_ref)| (nepers and radians as one complex log) over ``w``."""
    return float(np.max(np.abs(np.log(_response(x, poles, zeros, w) / h))))


def _minimax(x: np.ndarray, poles: int, zeros: int, w: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The least-squares fit ``x`` refitted towards the least largest error over ``w``.

    A reduction is judged by its largest error over the band (:attr:`Reduction.faithful`,
    and the design model's against the truth), while least squares spreads the error and
    leaves the most of it at the band's ends: on linear_sim's pitch the two-pole fit kept
    0.7° at the crossover and 5.4° at the slow end, where the slow dynamics left out bend
    the phase. Lawson's reweighting (each point's weight grown by its error, then refitted)
    moves the least-squares fit towards the Chebyshev one; the round with the least
    largest error is kept, so the result is never worse than the least-squares fit."""
    best_x, best_e = x, _max_error(x, poles, zeros, w, h)
    weight = np.ones_like(w)
    history = [best_e]
    for _ in range(MINIMAX_ROUNDS):
        if (
            len(history) > MINIMAX_STALL
            and best_e > (1.0 - MINIMAX_GAIN) * history[-1 - MINIMAX_STALL]
        ):
            break  # the last rounds no longer move the largest error
        e = np.abs(np.log(_response(x, poles, zeros, w) / h))
        if not np.all(np.isfinite(e)) or not e.mean() > 0.0:
            break
        weight = weight * np.sqrt(e / e.mean())  # a residual's weight: its square is Lawson's
        weight /= weight.mean()
        sol = _solve(x, poles, zeros, w, h, weight, 20)
        if sol is None:
            break
        x = sol.x
        err = _max_error(x, poles, zeros, w, h)
        if err < best_e:
            best_x, best_e = x, err
        history.append(best_e)
    return np.asarray(best_x)


def reductions(
    model: Plant, band: tuple[float, float], orders: Sequence[tuple[int, int]] = ORDERS
) -> list[Reduction]:
    """The faithful reductions of ``model`` over ``band`` (rad/s), simplest first
    (:data:`ORDERS`); the least wrong one alone when none is faithful, so the caller can
    say how far it is."""
    out: list[Reduction] = []
    for poles, zeros in orders:
        # A zero is started beyond the band on the fit without it: the same plant first.
        prev = next((r for r in out if r.order == (poles, zeros - 1)), None)
        start = None
        if prev is not None:
            x = prev.x
            start = np.array([*x[: 1 + poles + zeros - 1], math.log(3.0 * band[1]), x[-1]])
        r = fit_low_order(model, band, poles, zeros, start)
        if r is not None:
            out.append(r)
    faithful = [r for r in out if r.faithful]
    if faithful or not out:
        return faithful
    return [min(out, key=lambda r: r.mag_err_db / MAX_ERR_DB + r.phase_err_deg / MAX_ERR_DEG)]


def design_band(omega_grid: Sequence[float]) -> tuple[float, float]:
    """The band (rad/s) a reduction must hold over for a pole grid: from twice its
    slowest ω0 to twice its fastest, where the loop crosses over and the dominant poles
    lie (on hexa-sitl's grid 2–24 rad/s, about 0.3–4 Hz)."""
    return 2.0 * min(omega_grid), 2.0 * max(omega_grid)


@lru_cache(maxsize=32)
def _cached(num, den, delay, band) -> tuple[Reduction, ...]:
    return tuple(reductions(Plant(num, den, delay), band))


def reduce_and_tune(
    axis: str,
    model,
    omega_grid: Sequence[float],
    failed,
    run: Callable[[Plant, Plant], Any],
):
    """Tune ``model`` (an identified model with ``name`` and ``continuous``) on its
    reductions over :func:`design_band` of ``omega_grid``, simplest first, when its own
    design ``failed`` (an ``AxisTune`` without gains). ``run(design_plant, check_plant)``
    tunes on the reduction and checks on the full model. Returns the first tune with
    gains, naming the model designed on (``design_model``) and the reduction's error in
    ``reduction``; else ``failed`` with a warning saying why no reduction served."""
    cont = model.continuous
    band = design_band(omega_grid)
    found = _cached(tuple(cont.num), tuple(cont.den), float(cont.delay), band)
    why = ""
    for red in found:
        if not red.faithful:
            why = (
                f"its best reduction ({red.label}) is {red.mag_err_db:.1f} dB / "
                f"{red.phase_err_deg:.0f}° from it over {band[0]:g}–{band[1]:g} rad/s "
                f"(more than {MAX_ERR_DB:g} dB / {MAX_ERR_DEG:g}°)"
            )
            continue
        tu = run(red.plant, cont)
        if not tu.params or not tu.kp > 0.0:
            # a P of zero or less is no rate loop (the gates of hexagcs.tune.gates)
            why = f"its reduction to {red.label} had no feasible design with KP > 0 either"
            continue
        tu.design_model = f"{model.name} reduced to {red.label}"
        tu.reduction = red.as_dict()
        tu.warnings.insert(0, reduction_warning(model.name, red, tu.m))
        return tu
    if why:
        failed.warnings.insert(0, f"{model.name} had no feasible design and {why}")
    return failed


def reduction_warning(name: str, red: Reduction, m: float | None) -> str:
    """What designing on a reduction means for the flight, and when to act."""
    lo, hi = red.band
    return (
        f"designed on {name} reduced to {red.label} over {lo:g}–{hi:g} rad/s "
        f"({red.mag_err_db:.2f} dB / {red.phase_err_deg:.1f}° from {name} there): {name} "
        f"has slow poles or zeros that no PID moves left of −mα (m = {m:g}), so the poles "
        f"were placed on the reduction and the checks flew the gains on {name} itself. "
        "The flight follows the design in that band; nothing to change unless the "
        "verified step differs from the designed one"
    )


#: Band (Hz) over which a design model is compared with the simulator's truth, as
#: identification compares its models (``hexagcs.ident.truth``).
TRUTH_BAND_HZ = (0.3, 4.0)


def truth_error(plant: Plant, truth: object, band_hz: tuple[float, float] = TRUTH_BAND_HZ):
    """``{"max_mag_err_db", "max_phase_err_deg"}`` of ``plant`` against the simulator's
    ``truth`` (anything :func:`hexagcs.ident.truth.truth_response` takes) over
    ``band_hz``."""
    from hexagcs.ident.truth import truth_response

    f = np.geomspace(*band_hz, 200)
    h, dt = truth_response(truth, f)
    if dt:
        return None  # a discrete truth compares with sampled models, not this plant
    mag, ph = response_error(plant, h, 2.0 * np.pi * f)
    return {"max_mag_err_db": mag, "max_phase_err_deg": ph}


def design_truth(tu: Any, used: Any, truth: Any) -> dict[str, float] | None:
    """The model ``tu`` (an :class:`~hexagcs.tune.design.AxisTune`) was designed on (its
    reduction, or ``used`` itself) against the simulator's ``truth`` over :data:`hexagcs.tune.reduce.TRUTH_BAND_HZ`, the band a
    design model is judged over whether it was reduced or not; None without a truth or
    where the truth is discrete. Identification's own comparison (``truth`` of the row)
    spans the excitation's band, down to 0.1 Hz on thesis_sim: there every model misses
    the slow unstable pair by 8-10 dB and 50-70°, which the design band never sees."""
    from hexagcs.continuous import as_continuous

    if truth is None:
        return None
    if tu.reduction:
        return tu.reduction.get("error_vs_truth")
    if used.continuous is None:
        return None
    return truth_error(as_continuous(used.continuous), truth)
