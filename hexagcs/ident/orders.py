"""Order selection by Akaike's information criterion (AIC) and final prediction error (FPE).

With V the loss (mean squared prediction error), d the number of parameters and N the
number of prediction errors, as MATLAB ``aic``/``fpe`` compute them:

* AIC = N·ln V + 2d + N·(ln 2π + 1)
* FPE = V·(1 + d/N)/(1 − d/N)
* BIC = N·ln V + d·ln N + N·(ln 2π + 1)   (MATLAB's ``'BIC'``, Rissanen's MDL)

and, with validation data, ``"sim"``: the simulation fit % on the validation data, taking the
model with the fewest parameters whose fit is within ``tol`` percentage points of the best;
``"pred"`` does the same with the 5-step prediction fit. For an unstable plant (the thesis's
real-flight roll model) the right model's simulation diverges, so ``"sim"`` prefers wrong
models; the information criteria do not simulate and are the choice there.
The information criteria assume white prediction errors; after the 10th-order low-pass the
noise is strongly coloured and they keep rewarding extra parameters that model it, while
the validation simulation fit asks what the thesis asks (§5.5.1: the lowest order that
reproduces validation data).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from hexagcs.ident.arx import arx
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model

CRITERIA = ("aic", "fpe", "bic", "sim", "pred")
#: Horizon of the ``"pred"`` criterion (the thesis judges models by 5-step prediction).
PRED_HORIZON = 5
#: Fit % a smaller model may lose against the best and still be chosen by ``"sim"``.
SIM_TOLERANCE = 0.5


def information_criteria(loss: float, n_params: int, n: int) -> dict[str, float]:
    """AIC, FPE and BIC of a model with loss V, d parameters and N prediction errors."""
    if loss <= 0:
        loss = np.finfo(float).tiny  # a noise-free fit: the criteria go to −∞ together
    const = n * (np.log(2 * np.pi) + 1.0)
    return {
        "aic": float(n * np.log(loss) + 2 * n_params + const),
        "fpe": float(loss * (1 + n_params / n) / (1 - n_params / n)) if n > n_params else np.inf,
        "bic": float(n * np.log(loss) + n_params * np.log(n) + const),
    }


@dataclass
class OrderSelection:
    """The result of ``select_orders``.

    Attributes
    ----------
    orders
        The chosen orders, e.g. ``{"na": 2, "nb": 2, "nk": 1}``.
    criterion
        The criterion that chose them.
    table
        One row per candidate: its orders, loss, number of parameters and all criteria,
        sorted by the chosen criterion (best first).
    model
        The chosen model.
    """

    orders: dict
    criterion: str
    table: list[dict] = field(default_factory=list)
    model: Model | None = None


def choose(rows: list[dict], criterion: str, tol: float = SIM_TOLERANCE) -> dict:
    """The row ``criterion`` prefers; rows carry ``n_params``, the criteria and ``fit_val``."""
    if criterion in ("sim", "pred"):
        key = "fit_val" if criterion == "sim" else "fit_val_pred"
        best = max(r[key] for r in rows)
        ok = [r for r in rows if r[key] >= best - tol]
        return min(ok, key=lambda r: (r["n_params"], -r[key]))
    return min(rows, key=lambda r: (r[criterion], r["n_params"]))


def score(
    model: Model, validation: tuple[np.ndarray, np.ndarray] | None, offsets: bool = False
) -> dict:
    """A table row for ``model``: orders, loss, parameters, criteria and validation fit.

    ``offsets``: the validation record's means were removed (see ``validate.compare``).
    """
    row = {"orders": dict(model.orders), "loss": model.loss, "n_params": model.n_params}
    row.update(information_criteria(model.loss, model.n_params, model.n_samples))
    if validation is not None:
        # local import: validate depends on nothing here, but keep the module graph acyclic
        from hexagcs.ident.validate import compare

        u, y = validation
        row["fit_val"] = compare(model, u, y, offsets=offsets)[0]
        row["fit_val_pred"] = compare(model, u, y, k=PRED_HORIZON, offsets=offsets)[0]
    return row


def _check_criterion(criterion: str, validation: object | None) -> str:
    criterion = criterion.lower()
    if criterion not in CRITERIA:
        raise IdentError(f"unknown criterion {criterion!r}, use one of {', '.join(CRITERIA)}")
    if criterion in ("sim", "pred") and validation is None:
        raise IdentError(f"order selection by {criterion!r} needs validation data")
    return criterion


def select_orders(
    u: np.ndarray,
    y: np.ndarray,
    Ts: float,
    na: Iterable[int] = range(1, 5),
    nb: Iterable[int] = range(1, 5),
    nk: Iterable[int] = range(1, 4),
    criterion: str = "aic",
    proper: bool = True,
    validation: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = SIM_TOLERANCE,
    offsets: bool = False,
) -> OrderSelection:
    """Choose ARX orders over a grid (MATLAB ``arxstruc``/``selstruc``).

    For AIC, FPE and BIC every candidate is fitted to the same prediction errors (the
    samples after the longest lag of the grid), so their losses compare.

    Parameters
    ----------
    na, nb, nk
        Candidate orders.
    criterion
        ``"aic"`` (default), ``"fpe"``, ``"bic"``, or ``"sim"`` or ``"pred"`` (these need
        ``validation``).
    proper
        Skip candidates with nk + nb − 1 > na, whose B has more terms than A has poles: their
        continuous ZOH equivalent would need poles at z = 0 (no ``d2c``).
    validation
        ``(u_val, y_val)``; adds the validation simulation and 5-step prediction fits
        (``fit_val``, ``fit_val_pred``) to every row.
    tol
        Fit % tolerance of ``"sim"`` and ``"pred"``.
    offsets
        The validation record's means were removed: its fits estimate its offsets.
    """
    criterion = _check_criterion(criterion, validation)
    cands = [
        (a, b, k) for a, b, k in product(na, nb, nk) if b > 0 and not (proper and k + b - 1 > a)
    ]
    if not cands:
        raise IdentError("order selection: no candidate orders")
    n0max = max(max(a, k + b - 1) for a, b, k in cands)
    rows = []
    for a, b, k in cands:
        skip = n0max - max(a, k + b - 1)
        rows.append(score(arx(u[skip:], y[skip:], Ts, a, b, k), validation, offsets))
    best = choose(rows, criterion, tol)["orders"]
    fits = {"sim": "fit_val", "pred": "fit_val_pred"}

    def key(r: dict) -> float:
        return -r[fits[criterion]] if criterion in fits else r[criterion]

    return OrderSelection(
        orders=best, criterion=criterion, table=sorted(rows, key=key),
        model=arx(u, y, Ts, best["na"], best["nb"], best["nk"]),
    )  # fmt: skip


def select_model(
    candidates: list[Model],
    criterion: str = "aic",
    validation: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = SIM_TOLERANCE,
    offsets: bool = False,
) -> tuple[Model, list[dict]]:
    """The best of already fitted models of one structure, and the table of all."""
    criterion = _check_criterion(criterion, validation)
    rows = [score(m, validation, offsets) for m in candidates]
    best = choose(rows, criterion, tol)
    return candidates[rows.index(best)], rows
