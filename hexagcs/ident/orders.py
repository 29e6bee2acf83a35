"""Order selection by Akaike's information criterion (AIC) and final prediction error (FPE).

With V the loss (mean squared prediction error), d the number of parameters and N the
number of prediction errors, as MATLAB ``aic``/``fpe`` compute them:

* AIC = N·ln V + 2d + N·(ln 2π + 1)
* FPE = V·(1 + d/N)/(1 − d/N)
* BIC = N·ln V + d·ln N + N·(ln 2π + 1)   (MATLAB's ``'BIC'``, Rissanen's MDL)
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from hexagcs.ident.arx import arx
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model

CRITERIA = ("aic", "fpe", "bic")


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


def select_orders(
    u: np.ndarray,
    y: np.ndarray,
    Ts: float,
    na: Iterable[int] = range(1, 5),
    nb: Iterable[int] = range(1, 5),
    nk: Iterable[int] = range(1, 4),
    criterion: str = "aic",
    proper: bool = True,
) -> OrderSelection:
    """Choose ARX orders over a grid by AIC, FPE or BIC (MATLAB ``arxstruc``/``selstruc``).

    Every candidate is fitted to the same prediction errors (the samples after the
    longest lag of the grid), so their losses compare.

    Parameters
    ----------
    na, nb, nk
        Candidate orders.
    criterion
        ``"aic"`` (default), ``"fpe"`` or ``"bic"``.
    proper
        Skip candidates with nk + nb − 1 > na, whose B has more terms than A has poles: their
        continuous ZOH equivalent would need poles at z = 0 (no ``d2c``).
    """
    criterion = criterion.lower()
    if criterion not in CRITERIA:
        raise IdentError(f"unknown criterion {criterion!r}, use one of {', '.join(CRITERIA)}")
    cands = [
        (a, b, k)
        for a, b, k in product(na, nb, nk)
        if a + b > 0 and b > 0 and not (proper and k >= 1 and b > a) and not (proper and k == 0 and b > a + 1)
    ]
    if not cands:
        raise IdentError("order selection: no candidate orders")
    n0max = max(max(a, k + b - 1) for a, b, k in cands)
    rows, models = [], {}
    for a, b, k in cands:
        skip = n0max - max(a, k + b - 1)
        m = arx(u[skip:], y[skip:], Ts, a, b, k)
        crit = information_criteria(m.loss, m.n_params, m.n_samples)
        rows.append({"orders": dict(m.orders), "loss": m.loss, "n_params": m.n_params, **crit})
        models[(a, b, k)] = m
    rows.sort(key=lambda r: (r[criterion], r["n_params"]))
    best = rows[0]["orders"]
    return OrderSelection(
        orders=best, criterion=criterion, table=rows,
        model=arx(u, y, Ts, best["na"], best["nb"], best["nk"]),
    )  # fmt: skip


def select_process_type(
    candidates: dict[str, Model], criterion: str = "aic"
) -> tuple[str, list[dict]]:
    """The best of fitted process models (type string → model) by the given criterion."""
    rows = []
    for name, m in candidates.items():
        crit = information_criteria(m.loss, m.n_params, m.n_samples)
        rows.append({"orders": {"type": name}, "loss": m.loss, "n_params": m.n_params, **crit})
    rows.sort(key=lambda r: (r[criterion], r["n_params"]))
    return rows[0]["orders"]["type"], rows
