"""End-to-end identification of one axis: prepare, estimate, validate (chapter 5).

``identify`` follows the thesis's procedure: detrend and zero-phase low-pass the data
(§5.3.1), check that the input excites the band, estimate ARX, ARMAX, OE (or BJ) and
process models, choose orders where none are given, and judge every model on separate
validation data by simulation fit, k-step prediction fit and the residual tests of
Appendix B.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from hexagcs.ident import structures
from hexagcs.ident.closedloop import (
    describe_poles,
    shared_unstable_poles,
    unstable_poles,
    window_fit,
)
from hexagcs.ident.d2c import d2c
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model
from hexagcs.ident.orders import select_model, select_orders
from hexagcs.ident.preprocess import (
    DEFAULT_BAND_HZ,
    DEFAULT_CUTOFF_HZ,
    IdData,
    auto_detrend,
    check_excitation,
    check_same_rate,
    prepare,
    resample,
    split,
)
from hexagcs.ident.spectra import FrequencyResponse, disturbance_share, frequency_response
from hexagcs.ident.truth import TruthComparison, compare_to_truth
from hexagcs.ident.validate import ResidualAnalysis, compare, initial_label, residual_analysis

#: A simulation fit below this (%) of a model with an unstable pole: its simulation
#: diverges (an unstable ARX simulated over 300 s printed −4.5e119 %).
DIVERGED_FIT_PCT = -100.0
#: Windows (s) over which a diverging model's simulation fit is judged instead.
WINDOW_S = 2.0

#: Share of the output's variance in the excited band not explained by the excitation above
#: which a record's disturbance is worth a warning (hexa-sitl's smoke chirp: about 0.12 in
#: calm air).
DISTURBANCE_WARN = 0.5
#: Re-exported from the registry (``structures.DEFAULT_PROCESS_TYPES``).
DEFAULT_PROCESS_TYPES = structures.DEFAULT_PROCESS_TYPES


@dataclass
class IdentResult:
    """Everything ``identify`` found for one axis.

    Attributes
    ----------
    axis
        The axis name or None.
    raw_est
        The estimation record before detrending and filtering (for the PSD plots).
    est, val
        Prepared estimation and validation records.
    models
        One model per structure, fits filled in.
    best
        The model with the highest validation simulation fit (with ``criterion="sim"``) or
        k-step prediction fit (otherwise: an unstable plant's right model does not simulate).
    freq
        H1 frequency response of the estimation data with its coherence mask.
    residuals
        Residual analysis on the validation data, by model name.
    truth
        Comparison with the true plant, by model name (empty without a truth).
    selection
        Order-selection tables, by structure.
    band_hz
        The frequency band the input excites (used for the truth comparison).
    cutoff_hz
        The low-pass applied, or None.
    choice
        Which model won and why (``choice_reason``): ``model``, ``structure``, ``method``,
        ``criterion``, ``reason``.
    unstable_notes
        By model name, for models with an unstable pole: which poles, whether the
        simulation diverges and whether the truth has such a pole (``unstable_note``).
    """

    axis: str | None
    raw_est: IdData
    est: IdData
    val: IdData
    models: list[Model]
    best: Model
    freq: FrequencyResponse
    residuals: dict[str, ResidualAnalysis] = field(default_factory=dict)
    truth: dict[str, TruthComparison] = field(default_factory=dict)
    selection: dict[str, list[dict]] = field(default_factory=dict)
    band_hz: tuple[float, float] = (0.1, 5.0)
    cutoff_hz: float | None = None
    choice: dict = field(default_factory=dict)
    unstable_notes: dict[str, str] = field(default_factory=dict)


def parse_orders(structure: str, orders: Sequence | Mapping | str) -> dict:
    """Orders as a dict from MATLAB's positional form (``[na nb nk]`` for ARX…).

    A process model takes its type string (``"P2D"``) instead.
    """
    return structures.get(structure).parse_orders(orders)


def fit_model(
    data: IdData, structure: str, orders: Mapping, band_hz: tuple[float, float] | None = None
) -> Model:
    """Estimate one model of ``structure`` with ``orders`` (a dict from ``parse_orders``).

    The model carries the registered name even when its estimator is another's (an FIR
    estimated as an ARX without poles). ``band_hz`` limits the frequency-domain fits.
    """
    st = structures.get(structure)
    why = st.usable(data)
    if why:
        raise IdentError(why)
    if st.fit_data is not None:
        m = st.fit_data(data, dict(orders), band_hz)
    else:
        m = st.estimate(data.u, data.y, data.Ts, dict(orders), data.axis)
    if m.structure != st.name:
        m.structure = st.name
    return m


#: A map-like callable, ``mapper(func, iterable)``: the built-in ``map``, or the ``map`` of
#: a process pool to fit candidate models side by side (like scipy's ``workers``).
Mapper = Callable[[Callable, Iterable], Iterator]


def _fit_or_none(
    data: IdData, structure: str, band_hz: tuple[float, float] | None, orders: dict
) -> Model | None:
    try:
        return fit_model(data, structure, orders, band_hz)
    except (IdentError, np.linalg.LinAlgError, ValueError):
        return None  # e.g. too little data for the larger candidate, a degenerate fit


def _fit_candidates(
    est: IdData, structure: str, cands: list[dict], mapper: Mapper = map,
    band_hz: tuple[float, float] | None = None,
) -> Iterator[Model | None]:  # fmt: skip
    """Fits of every candidate, in their order; a pool's ``map`` has started them all."""
    fit = partial(_fit_or_none, est, structure, band_hz)
    if len(cands) < 2 or mapper is map:
        return map(fit, cands)
    cost = structures.get(structure).cost
    order = sorted(range(len(cands)), key=lambda i: -cost(cands[i]))
    fits = mapper(fit, [cands[i] for i in order])
    return _unsorted(fits, order)


def _unsorted(fits: Iterator, order: list[int]) -> Iterator:
    """The results of the candidates submitted in ``order`` back in the candidates' order."""
    out: list = [None] * len(order)
    for i, m in zip(order, fits, strict=True):
        out[i] = m
    yield from out


def _pick(
    fits: Iterable[Model | None], structure: str, val: IdData, criterion: str
) -> tuple[Model, list]:
    fitted = [m for m in fits if m]
    if not fitted:
        raise IdentError(f"no {structure} model could be fitted")
    best, table = select_model(fitted, criterion, (val.u, val.y), offsets=_offsets(val))
    choose = structures.get(structure).choose
    if choose is not None:
        best = choose(fitted, val, _offsets(val))
    return best, table


def _merit(model: Model, criterion: str) -> float:
    fit = model.fit_sim if criterion == "sim" else model.fit_pred
    return -np.inf if fit is None or not np.isfinite(fit) else fit


def _offsets(data: IdData) -> bool:
    """Whether fits on ``data`` estimate its offsets: when preparation removed its means."""
    return data.detrended is not None


def evaluate(model: Model, est: IdData, val: IdData, k_pred: int = 5) -> Model:
    """Fill in the continuous equivalent and the fits of ``model`` (in place; returned).

    The fits start from the estimated initial state, as MATLAB ``compare``'s; on a record
    whose means were removed the input and output offsets are estimated too
    (``validate.compare``). ``fit_initial`` says which, for the validation fits.
    """
    if model.continuous is None:
        try:
            model.continuous = d2c(model)
        except IdentError:
            model.continuous = None  # e.g. a pole on the negative real axis
    model.unstable = bool(np.any(np.abs(model.poles()) > 1.0 + 1e-9))
    fit_est = compare(model, est.u, est.y, offsets=_offsets(est))[0]
    fit_sim = compare(model, val.u, val.y, offsets=_offsets(val))[0]
    model.fit_pred = compare(model, val.u, val.y, k=k_pred, offsets=_offsets(val))[0]
    model.k_pred = k_pred
    model.fit_initial = initial_label("estimate", _offsets(val))
    model.diverges = model.unstable and not (min(fit_est, fit_sim) > DIVERGED_FIT_PCT)
    if model.unstable:
        # a simulation over a whole record means nothing for a model with an unstable pole:
        # judge it over windows, each from its own initial state (closedloop.window_fit)
        model.fit_window = window_fit(model, val.u, val.y, WINDOW_S, offsets=_offsets(val))
    if model.diverges:
        fit_est = window_fit(model, est.u, est.y, WINDOW_S, offsets=_offsets(est))
        fit_sim = model.fit_window
    model.fit_est, model.fit_sim = fit_est, fit_sim
    return model


def _merit_text(m: Model, criterion: str) -> str:
    what = "simulation" if criterion == "sim" else f"{m.k_pred}-step prediction"
    fit = _merit(m, criterion)
    windows = criterion == "sim" and m.diverges
    return (f"{fit:.1f} % validation {what} fit"
            + (f" over {WINDOW_S:g} s windows (it is unstable)" if windows else ""))  # fmt: skip


def _structure_names(structure: str | Sequence[str] | None, data: IdData) -> list[str]:
    """The structures asked for; None: the registry's defaults, the closed-loop methods only
    where the record holds what they need."""
    if structure is None:
        return [s for s in structures.default_names() if not structures.get(s).usable(data)]
    return [structure] if isinstance(structure, str) else list(structure)


def _as_input(data: IdData | None, logged: bool) -> IdData | None:
    """``data`` with u as delivered (``logged`` False) or as logged, without the other."""
    if data is None:
        return None
    u = data.u_logged if logged and data.u_logged is not None else data.u
    return replace(data, u=u, u_logged=None)


def _identify_either_input(data: IdData, validation: IdData | None, kw: dict) -> IdentResult:
    """Identify from what the motors delivered and from the logged output, and keep the
    input whose closed-loop fits validate better; say which in the result's ``choice``.

    Neither input is right everywhere: recovering the clipped motors' torque through the
    linear mixer ignores that thrust goes with the square of rotor speed. On hexa-sitl's
    yaw, flown as the thesis flew it, the delivered controls took the frequency response
    from 1.7 dB under the truth to 0.8 dB over it; on its roll the logged output had been
    within 0.5 dB and the delivered one was 0.8 dB over. The closed-loop fits (excitation
    as instrument) decide, because their validation tells which input a linear model of
    u → y describes; a direct fit, biased by the fed-back noise, can validate well on one
    record by chance (an ARX model of that yaw validated 4 points better than the
    frequency-domain fit and was 3.6 dB off the truth at 4 Hz).
    """
    names = _structure_names(kw["structure"], data)
    closed = [n for n in names
              if structures.get(n).method != "direct" and not structures.get(n).usable(data)]  # fmt: skip
    # the closed-loop fits alone judge the inputs (cheap); then the full set on the one kept
    judge_kw = {**kw, "structure": closed} if closed and kw["orders"] is None else kw
    results, errors = {}, []
    for logged in (False, True):
        try:
            results[logged] = identify(_as_input(data, logged),
                                       validation=_as_input(validation, logged), **judge_kw)  # fmt: skip
        except IdentError as exc:
            errors.append(exc)
    if not results:
        raise errors[0]
    crit = kw["criterion"]

    def judge(res: IdentResult) -> Model:
        closed_fits = [m for m in res.models if structures.get(m.structure).method != "direct"]
        return max(closed_fits or res.models, key=lambda m: _merit(m, crit))

    pick = max(results, key=lambda lg: _merit(judge(results[lg]), crit))
    mine = judge(results[pick])
    other = judge(results[not pick]) if len(results) == 2 else None
    r = results[pick]
    if judge_kw is not kw:
        r = identify(_as_input(data, pick), validation=_as_input(validation, pick), **kw)
    names_of = {False: "the controls the motors delivered", True: "the controller output as logged"}
    r.choice["input"] = "logged" if pick else "delivered"
    why = f"input: {names_of[pick]} (a motor clipped in the record)"
    if other is not None:
        why += (f": {mine.name} {_merit_text(mine, crit)} against {other.name} "
                f"{_merit_text(other, crit)} with {names_of[not pick]}")  # fmt: skip
    r.choice["reason"] += f"; {why}"
    return r


def choice_reason(models: Sequence[Model], best: Model, criterion: str) -> dict:
    """Which model ``identify`` chose, by which method, and why, for reports and ``--json``."""
    st = structures.get(best.structure)
    others = sorted((m for m in models if m is not best), key=lambda m: -_merit(m, criterion))
    reason = f"{best.name} ({st.method}) has the highest: {_merit_text(best, criterion)}"
    if others:
        o = others[0]
        reason += (
            f"; next {o.name} ({structures.get(o.structure).method}), {_merit_text(o, criterion)}"
        )
    return {"model": best.name, "structure": best.structure, "method": st.method,
            "criterion": criterion, "reason": reason}  # fmt: skip


def _truth_unstable_poles(truth: object | None) -> np.ndarray | None:
    """The truth's right-half-plane poles (rad/s), or None when its poles are not known."""
    from hexagcs.ident.model import ContinuousModel

    if isinstance(truth, ContinuousModel):
        return unstable_poles(truth)
    den = getattr(truth, "den", None)
    if den is not None and not getattr(truth, "dt", 0):
        try:  # a python-control transfer function
            return unstable_poles(ContinuousModel(np.ravel([1.0]), np.ravel(den[0][0]), 0.0))
        except (TypeError, IndexError, ValueError):
            return None
    return None


def unstable_note(model: Model, truth_poles: np.ndarray | None = None) -> str:
    """What a model's unstable poles mean, in a sentence ("" for a stable model).

    Says which poles lie in the right half plane, whether the model's simulation over the
    records diverges (its fits are then over windows) and, with a truth, whether the
    vehicle itself has such a pole: hexa-sitl's roll and pitch do (blade flapping makes
    a slow unstable pendulum pair near 0.14 Hz), its yaw does not.
    """
    if not model.unstable:
        return ""
    rhp = unstable_poles(model.continuous)
    where = f"poles {describe_poles(rhp)} in the right half plane" if rhp.size else (
        "a pole outside the unit circle")  # fmt: skip
    text = f"unstable: {where}"
    text += (f"; its simulation diverges, so its fits are over {WINDOW_S:g} s windows"
             if model.diverges else "; its simulation stays bounded over these records")  # fmt: skip
    if truth_poles is not None and rhp.size:
        shared = shared_unstable_poles(rhp, truth_poles)
        if all(shared):
            text += "; the truth has such poles too"
        elif truth_poles.size:
            text += f"; the truth's unstable poles are {describe_poles(truth_poles)}, not these"
        else:
            text += "; the truth is stable: these poles are spurious"
    return text


def intersample_delay(data: IdData) -> float:
    """Delay (s) to add to the continuous equivalent of a model fitted to ``data``.

    ``d2c`` assumes the input was held for a whole sample, which lags the sampled response by
    Ts/2 at low frequencies. A record resampled down from a faster hold (Ts > ``hold_ts``)
    only carries the faster hold's lag, ``hold_ts``/2: the ZOH equivalent then comes out
    (Ts − hold_ts)/2 too early, a phase lead of 24° at 4 Hz for 60 Hz data read at 20 Hz.
    """
    if 0.0 < data.hold_ts < data.Ts:
        return 0.5 * (data.Ts - data.hold_ts)
    return 0.0


def _resampled(
    est: IdData, val: IdData, fs: float, cutoff_hz: float | None
) -> tuple[IdData, IdData]:
    if fs >= est.fs:
        raise IdentError(f"resampling to {fs:g} Hz: the data are at {est.fs:g} Hz, choose lower")
    if cutoff_hz and fs <= 2.0 * cutoff_hz:
        raise IdentError(
            f"resampling to {fs:g} Hz would alias the {cutoff_hz:g} Hz band: choose above "
            f"{2 * cutoff_hz:g} Hz"
        )
    return resample(est, fs), resample(val, fs)


def identify(
    data: IdData,
    structure: str | Sequence[str] | None = None,
    orders: Sequence | Mapping | str | None = None,
    *,
    validation: IdData | None = None,
    split_fraction: float = 2.0 / 3.0,
    prepare_data: bool = True,
    detrend: str | None = "auto",
    cutoff_hz: float | None = None,
    resample_hz: float | None = None,
    band_hz: tuple[float, float] | None = None,
    k_pred: int = 5,
    criterion: str = "sim",
    truth: object | None = None,
    max_lag: int = 20,
    mapper: Mapper = map,
) -> IdentResult:
    """Identify one axis from input–output data.

    Parameters
    ----------
    data
        Estimation data (or all data when ``validation`` is None: it is then split
        ``split_fraction`` : rest, in time order).
    structure
        One of ``"arx"``, ``"armax"``, ``"oe"``, ``"bj"``, ``"process"`` (or another
        registered in ``structures``), a sequence of them, or None for the registry's
        defaults (ARX, ARMAX, OE and process).
    orders
        For a single structure, MATLAB's positional orders (ARX ``[na, nb, nk]``, ARMAX
        ``[na, nb, nc, nk]``, OE ``[nb, nf, nk]``, BJ ``[nb, nc, nd, nf, nk]``, process
        ``"P2D"``); for several, a mapping structure → orders. Missing orders are chosen: ARX
        over na ∈ 1…4, nb ≤ na, nk ∈ 1…3 by ``criterion``; OE and BJ take nf = na and the ARX
        nb, nk; ARMAX takes nc = 1; process models P1, P2, P2D, P3 are chosen by ``criterion``.
    validation
        Separate validation data at the same rate.
    prepare_data
        Detrend and low-pass both records (10th-order Butterworth, zero phase).
    detrend
        ``"constant"`` (remove means), ``"linear"``, None (nothing) or ``"auto"``: nothing
        for records marked ``at_trim`` (campaign datasets, flown from a trimmed hover),
        the means otherwise (see ``preprocess.prepare`` and ``preprocess.auto_detrend``).
    cutoff_hz
        Low-pass cut-off; default the record's ``filter_hz`` (a campaign dataset's, from
        its mission), else 5 Hz (roll, pitch, unknown) or 2 Hz (yaw).
    resample_hz
        After the low-pass, resample both records to this rate (MATLAB's ``resample`` of
        iddata); the models then have ``Ts = 1/resample_hz``. Closed-loop data sampled far
        above the low-pass carry nothing above the cut-off: equation-error structures (ARX,
        ARMAX) then place poles freely out there, and the sensor noise fed back through
        the controller biases them. A rate of three to four times the cut-off fills the
        band (see docs/identification.md).
    band_hz
        Band that must be excited; default 0.1 Hz to the cut-off.
    k_pred
        Prediction horizon of ``fit_pred`` (thesis: 5 steps).
    criterion
        Order selection: ``"sim"`` (default; validation simulation fit, parsimonious),
        ``"pred"`` (the same with 5-step prediction), ``"aic"``, ``"fpe"`` or ``"bic"``
        (see ``orders``; for an unstable plant use an information criterion).
    truth
        Optional true plant (see ``truth.compare_to_truth``) compared over ``band_hz``.
    max_lag
        Lags of the residual tests.
    mapper
        Map-like callable the candidate models of one structure are fitted with (the
        process-model types); a pool's ``map`` fits them side by side, with the same result.

    Returns
    -------
    IdentResult
    """
    if data.u_logged is not None or (validation is not None and validation.u_logged is not None):
        kw = dict(structure=structure, orders=orders, split_fraction=split_fraction,
                  prepare_data=prepare_data, detrend=detrend, cutoff_hz=cutoff_hz,
                  resample_hz=resample_hz, band_hz=band_hz, k_pred=k_pred, criterion=criterion,
                  truth=truth, max_lag=max_lag, mapper=mapper)  # fmt: skip
        return _identify_either_input(data, validation, kw)
    if validation is None:
        raw_est, raw_val = split(data, split_fraction)
    else:
        check_same_rate(data, validation)
        raw_est, raw_val = data, validation
    axis = data.axis
    if cutoff_hz is not None:
        cut = cutoff_hz
    elif data.filter_hz > 0:
        cut = data.filter_hz  # what the experiment was designed for (the mission's filter_hz)
    else:
        cut = DEFAULT_CUTOFF_HZ.get(axis or "", 5.0)
    if prepare_data:
        est = prepare(raw_est, cutoff_hz=cut, detrend_kind=auto_detrend(raw_est, detrend))
        val = prepare(raw_val, cutoff_hz=cut, detrend_kind=auto_detrend(raw_val, detrend))
    else:
        est, val = raw_est, raw_val
    if resample_hz is not None:
        est, val = _resampled(est, val, resample_hz, cut if prepare_data else None)
    if band_hz is None:
        lo = DEFAULT_BAND_HZ.get(axis or "", (0.1, 5.0))[0]
        band_hz = (lo, min(cut, 0.45 * est.fs) if cut else 0.45 * est.fs)
    check_excitation(est, band_hz)

    names = _structure_names(structure, est)
    chosen = {s: structures.get(s) for s in names}
    for st in chosen.values():
        why = st.usable(est)
        if why:
            raise IdentError(why)
    if orders is not None and not isinstance(orders, Mapping) and len(names) != 1:
        raise IdentError("orders given for several structures: pass a mapping structure → orders")
    given: dict[str, dict] = {}
    if orders is not None:
        if isinstance(orders, Mapping) and set(orders) <= set(structures.names()):
            given = {s: parse_orders(s, o) for s, o in orders.items()}
        else:
            given = {names[0]: parse_orders(names[0], orders)}

    selection: dict[str, list[dict]] = {}
    # Structures whose candidates need no ARX orders (process models): with a pool their
    # candidates start fitting now, beside the order selection and the other structures.
    started = {}
    for s, st in chosen.items():
        if s not in given and st.candidates is not None and not st.uses_arx_orders:
            started[s] = _fit_candidates(est, s, st.candidates(None), mapper, band_hz)
    arx_orders = given.get("arx")
    needs_arx = any(
        s not in given and (st.candidates is None or st.uses_arx_orders) for s, st in chosen.items()
    )
    if needs_arx and arx_orders is None:
        sel = select_orders(est.u, est.y, est.Ts, criterion=criterion, validation=(val.u, val.y),
                            offsets=_offsets(val))  # fmt: skip
        arx_orders = sel.orders
        selection["arx"] = sel.table
    models: list[Model] = []
    for s, st in chosen.items():
        if s in given:
            m = fit_model(est, s, given[s], band_hz)
        elif st.candidates is None:  # the ARX order search chose them
            m = fit_model(est, s, arx_orders)
        else:
            fits = started.pop(s, None)
            if fits is None:
                fits = _fit_candidates(est, s, st.candidates(arx_orders), mapper, band_hz)
            m, selection[s] = _pick(fits, s, val, criterion)
        models.append(evaluate(m, est, val, k_pred))
    shift = intersample_delay(est)
    for m in models:
        if shift and m.continuous is not None:
            m.continuous = m.continuous.with_delay(m.continuous.delay + shift)

    best = max(models, key=lambda m: _merit(m, criterion))
    result = IdentResult(
        axis=axis, raw_est=raw_est, est=est, val=val, models=models, best=best,
        choice=choice_reason(models, best, criterion),
        freq=frequency_response(est.u, est.y, est.fs), selection=selection,
        band_hz=tuple(band_hz), cutoff_hz=cut if prepare_data else None,
    )  # fmt: skip
    truth_rhp = _truth_unstable_poles(truth)
    for m in models:
        note = unstable_note(m, truth_rhp)
        if note:
            result.unstable_notes[m.name] = note
        result.residuals[m.name] = residual_analysis(m, val.u, val.y, max_lag=max_lag)
        if truth is not None:
            result.truth[m.name] = compare_to_truth(m, truth, band_hz, hold_ts=est.hold_ts)
    return result


def disturbance_of(result) -> dict[str, Any]:
    """The disturbance's share of an identification record (``result``: an
    :class:`~hexagcs.ident.pipeline.IdentResult`): the output variance within the excited band
    that the excitation does not explain (:func:`hexagcs.ident.spectra.disturbance_share`),
    measured against the known excitation where the record has it, else against the input."""
    est = result.est
    x, by = (est.r, "excitation") if est.r is not None and np.ptp(est.r) > 0 else (est.u, "input")
    share = disturbance_share(x, est.y, est.fs, result.band_hz)
    return {
        "share": round(share, 4) if math.isfinite(share) else None,
        "against": by,
        "band_hz": [round(float(b), 3) for b in result.band_hz],
    }


def disturbance_warning(axis: str, disturbance: Mapping[str, Any]) -> str:
    """The warning for a record the disturbance drove more than :data:`DISTURBANCE_WARN`."""
    lo, hi = disturbance["band_hz"]
    return (
        f"{axis}: {100 * disturbance['share']:.0f} % of the rate's variance in {lo:g}-{hi:g} Hz "
        f"is not explained by the {disturbance['against']} (wind, turbulence or sensor "
        "noise): the model rests on the rest; fly a longer or repeated chirp, a larger "
        "amplitude, or in calmer air"
    )
