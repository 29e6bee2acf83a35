"""From a flown campaign to gains: identify each axis, design its PID, check it.

The campaign screen's analysis step, without any UI: :func:`identify_and_tune` reads the
campaign directory's data sets (``hexagcs.ident.datafiles.read_campaign``), identifies
every axis (``hexagcs.ident.identify``), takes the best model's continuous form as the
plant, places the dominant poles (``hexagcs.tune.design``), checks the loop as it will fly
(``hexagcs.tune.check``) and maps the gains onto the vehicle's parameters. It is CPU work
and blocking; the screen runs it in a thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexagcs.errors import HexaError

#: None: the fastest pole pair whose flown loop keeps the phase margin autotune wants
#: (:func:`hexagcs.tune.autotune.tune_axis`).
DEFAULT_POLE: complex | None = None
DEFAULT_M = 3.0


def auto_pole(
    num: np.ndarray, den: np.ndarray, delay: float, axis: str, m: float, rate_hz: float
) -> complex | None:
    """The pole pair autotune would choose for this plant (None if none can be placed)."""
    from hexagcs.tune import OnboardLoop
    from hexagcs.tune.autotune import tune_axis as autotune_axis

    cont = {"num": list(num), "den": list(den), "delay": float(delay)}
    try:
        return autotune_axis(axis, cont, OnboardLoop(rate_hz=rate_hz), m).lam
    except (HexaError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None


@dataclass
class AxisTuning:
    """Identification and tuning of one axis; ``error`` says why a step failed.

    Attributes
    ----------
    axis : str
        ``"roll"``, ``"pitch"`` or ``"yaw"``.
    model : str
        Name of the chosen model, e.g. ``"armax(2,2,1,1)"``.
    fit : float or None
        Validation simulation fit of that model (%).
    val_t, val_y, val_sim : ndarray
        Validation time, measured output and the model's simulated output (for plots).
    gains : dict
        Parameter name → value for the vehicle (empty when the design failed).
    kp, ki, kd : float or None
        Continuous gains of the design.
    step_t, step_designed, step_flown : ndarray
        Normalised step responses of the design and of the loop as flown.
    warnings : tuple of str
        Warnings of the flown-loop check.
    num, den, delay
        The plant (continuous form of the chosen model), kept to tune again.
    pole : complex or None
        The dominant pole the gains place.
    """

    axis: str
    model: str = ""
    num: tuple[float, ...] = ()
    den: tuple[float, ...] = ()
    delay: float = 0.0
    pole: complex | None = None
    fit: float | None = None
    val_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    val_y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    val_sim: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gains: dict[str, float] = field(default_factory=dict)
    kp: float | None = None
    ki: float | None = None
    kd: float | None = None
    step_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_designed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_flown: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warnings: tuple[str, ...] = ()
    error: str = ""


def tune_axis(
    axis: str,
    num: np.ndarray,
    den: np.ndarray,
    delay: float,
    pole: complex | None = DEFAULT_POLE,
    m: float = DEFAULT_M,
    rate_hz: float = 60.0,
    out: AxisTuning | None = None,
) -> AxisTuning:
    """Design and check the rate PID of ``axis`` for the plant ``num/den·e^(−delay·s)``.

    ``pole`` None picks it as autotune does (see :func:`auto_pole`).
    """
    from hexagcs.tune import OnboardLoop, Plant, check, design, onboard_gains

    res = out if out is not None else AxisTuning(axis)
    res.num, res.den, res.delay = tuple(map(float, num)), tuple(map(float, den)), float(delay)
    res.error = ""
    res.gains = {}
    if pole is None:
        pole = auto_pole(num, den, delay, axis, m, rate_hz)
        if pole is None:
            res.error = "tuning: no dominant pole pair on autotune's grid could be placed"
            return res
    res.pole = pole
    try:
        plant = Plant(tuple(num), tuple(den), float(delay))
        d = design(plant, pole, m)
        loop = OnboardLoop(rate_hz=rate_hz)
        report = check(d, loop, axis=axis)
        gains = onboard_gains(d.kp, d.ki, d.kd, axis, tf=loop.tf, imax=loop.imax, spw=loop.spw)
    except HexaError as exc:
        res.error = f"tuning: {exc}"
        return res
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # Numerical trouble with an odd model is a result to show, not a crash.
        res.error = f"tuning: {type(exc).__name__}: {exc}"
        return res
    res.kp, res.ki, res.kd = d.kp, d.ki, d.kd
    res.gains = gains.params()
    res.step_t = report.t
    res.step_designed = report.y_designed
    res.step_flown = report.y_flown
    res.warnings = tuple(report.warnings)
    return res


def identify_and_tune(
    campaign_dir: str | Path,
    pole: complex | None = DEFAULT_POLE,
    m: float = DEFAULT_M,
    rate_hz: float = 60.0,
) -> list[AxisTuning]:
    """Identify and tune every axis the campaign has data for.

    Raises
    ------
    hexagcs.ident.IdentError
        When the directory has no data sets at all. Failures of one axis are reported
        in its :attr:`AxisTuning.error` instead.
    """
    from hexagcs.ident import compare, identify
    from hexagcs.ident.datafiles import read_campaign

    sets, truths = read_campaign(campaign_dir)
    results: list[AxisTuning] = []
    for axis, (est, val) in sets.items():
        res = AxisTuning(axis)
        results.append(res)
        try:
            ident = identify(est, validation=val, truth=truths.get(axis))
        except HexaError as exc:
            res.error = f"identification: {exc}"
            continue
        best = ident.best
        res.model = best.name
        res.fit = best.fit_sim
        fit, yhat = compare(best, ident.val.u, ident.val.y)
        res.val_t = ident.val.t - ident.val.t[0]
        res.val_y = np.asarray(ident.val.y)
        res.val_sim = np.asarray(yhat)
        if res.fit is None:
            res.fit = fit
        cont = best.continuous
        if cont is None:
            res.error = f"identification: {best.name} has no continuous form"
            continue
        tune_axis(axis, cont.num, cont.den, cont.delay, pole, m, rate_hz, out=res)
    return results


def retune(
    results: list[AxisTuning], pole: complex | None, m: float, rate_hz: float = 60.0
) -> list[AxisTuning]:
    """Design again for another pole and dominance factor, on the same models."""
    for r in results:
        if r.den:
            tune_axis(r.axis, np.array(r.num), np.array(r.den), r.delay, pole, m, rate_hz, r)
    return results


def parse_design(text: str) -> tuple[complex | None, float]:
    """``"-2+4j 3"`` → (λ, m); m may be left out (then :data:`DEFAULT_M`); a pole of
    ``auto`` gives None (autotune's choice).

    Raises
    ------
    UsageError
        For text that is not a pole (and a number).
    """
    from hexagcs.errors import UsageError
    from hexagcs.tune.dominant_poles import parse_pole

    parts = text.split()
    if not parts or len(parts) > 2:
        raise UsageError("write the pole (or auto) and optionally m, e.g. -2+4j 3")
    pole = None if parts[0].lower() == "auto" else parse_pole(parts[0])
    try:
        m = float(parts[1]) if len(parts) == 2 else DEFAULT_M
    except ValueError:
        raise UsageError(f"m must be a number, got {parts[1]!r}") from None
    return pole, m


def all_gains(results: list[AxisTuning]) -> dict[str, float]:
    """The parameters of every axis that was tuned."""
    out: dict[str, float] = {}
    for r in results:
        out.update(r.gains)
    return out
