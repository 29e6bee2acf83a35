"""The identification structures in one registry: name, orders, estimator, order search.

Adding a structure is one ``register(Structure(...))`` here (or in a caller's module): the
pipeline, the command line (``--structure``, ``--orders``), model names and the ``--json``
summary all read it from the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hexagcs.ident import closedloop, filtered
from hexagcs.ident.arx import arx
from hexagcs.ident.errors import IdentError
from hexagcs.ident.model import Model
from hexagcs.ident.pem import armax, bj, oe
from hexagcs.ident.process import procest

if TYPE_CHECKING:
    from hexagcs.ident.model import ContinuousModel
    from hexagcs.ident.preprocess import IdData

#: ``estimate(u, y, Ts, orders, axis)``: the model of one structure with the given orders.
Estimator = Callable[[np.ndarray, np.ndarray, float, dict, "str | None"], Model]
#: ``fit_data(data, orders, band_hz)``: the model of a structure that needs more of the
#: record than u and y (the excitation, the known loop: see ``Structure.needs``).
DataEstimator = Callable[["IdData", dict, "tuple[float, float] | None"], Model]
#: ``continuous_at(model, theta)``: the continuous model of ``model`` with parameters theta.
ContinuousAt = Callable[[Model, np.ndarray], "ContinuousModel"]
#: ``candidates(arx_orders)``: orders to try when none are given; ``arx_orders`` are those the
#: ARX order search chose (None for a structure whose candidates do not derive from them).
Candidates = Callable[["dict | None"], list[dict]]


@dataclass(frozen=True)
class Structure:
    """One model structure.

    Attributes
    ----------
    name
        As ``--structure`` and ``Model.structure`` spell it.
    order_names
        Its integer orders in MATLAB's order (``("na", "nb", "nk")`` for ARX); empty for a
        structure that takes a type string instead (process models).
    free
        The polynomials of A·y = B/F·u + C/D·e it estimates (the others are 1).
    estimate
        The estimator (see ``Estimator``).
    candidates
        The order search when no orders are given (see ``Candidates``); None: the ARX order
        search (``orders.select_orders``) itself.
    uses_arx_orders
        ``candidates`` derive from the orders the ARX search chose.
    default
        Tried by ``identify`` when no structure is given.
    cost
        Relative cost of fitting one candidate (a pool given the longest first packs them
        tighter).
    needs
        What the estimator needs of the record besides u and y: ``"r"`` (the excitation,
        ``IdData.r``) and ``"loop"`` (the known controller, ``IdData.loop``). A default
        structure whose needs a record does not meet is left out for that record.
    fit_data
        The estimator for such a structure (see ``DataEstimator``); ``estimate`` then only
        says so.
    continuous_at
        For a structure whose parameters are continuous (not the coefficients of b, f):
        the continuous model for given parameters (the uncertainty module's map).
    method
        The identification method in words, for reports (direct, indirect, …).
    choose
        Picks among the fitted candidates, given them and the validation record (and
        whether its offsets are estimated), instead of the order-selection criterion:
        the frequency-domain fits judge unstable candidates over windows
        (``choose_by_validation``).
    """

    name: str
    order_names: tuple[str, ...]
    free: tuple[str, ...]
    estimate: Estimator
    candidates: Candidates | None = None
    uses_arx_orders: bool = False
    default: bool = False
    cost: Callable[[dict], float] = field(default=lambda orders: 1.0)
    needs: tuple[str, ...] = ()
    fit_data: DataEstimator | None = None
    continuous_at: ContinuousAt | None = None
    method: str = "direct"
    choose: Callable[[list[Model], IdData, bool], Model] | None = None

    def usable(self, data: IdData) -> str:
        """Why ``data`` cannot be fitted with this structure ("" when it can)."""
        missing = [n for n in self.needs if getattr(data, n, None) is None]
        if not missing:
            return ""
        what = {"r": "the excitation signal", "loop": "the onboard controller's parameters"}
        return f"{self.name} needs {' and '.join(what.get(n, n) for n in missing)}"

    def parse_orders(self, orders: Sequence | Mapping | str) -> dict:
        """Orders as a dict from MATLAB's positional form (``[na nb nk]`` for ARX…).

        A structure without integer orders (process) takes its type string (``"P2D"``).
        """
        if not self.order_names:
            return _type_orders(self.name, orders)
        names = self.order_names
        if isinstance(orders, Mapping):
            missing = [n for n in names if n not in orders]
            if missing:
                raise IdentError(f"{self.name} orders miss {', '.join(missing)}")
            vals = [orders[n] for n in names]
        else:
            vals = list(orders)
        if len(vals) != len(names):
            raise IdentError(
                f"{self.name} takes {len(names)} orders ({' '.join(names)}), got {len(vals)}"
            )
        try:
            ints = [int(v) for v in vals]
        except (TypeError, ValueError) as exc:
            raise IdentError(f"{self.name} orders must be integers, got {vals}") from exc
        if any(i != float(v) or i < 0 for i, v in zip(ints, vals, strict=True)):
            raise IdentError(f"{self.name} orders must be non-negative integers, got {vals}")
        return dict(zip(names, ints, strict=True))

    def label(self, orders: Mapping) -> str:
        """A short model name such as ``arx(2,2,1)`` or ``process(P2D)``."""
        if not self.order_names:
            return f"{self.name}({orders['type']})"
        return f"{self.name}({','.join(str(orders[k]) for k in self.order_names)})"


def _type_orders(name: str, orders: Sequence | Mapping | str) -> dict:
    if isinstance(orders, Mapping):
        return {"type": str(orders["type"])}
    if isinstance(orders, str):
        return {"type": orders}
    if len(orders) != 1:
        raise IdentError(f"a {name} model takes one type string such as P2 or P2D")
    return {"type": str(orders[0])}


_REGISTRY: dict[str, Structure] = {}


def register(structure: Structure) -> Structure:
    """Add (or replace) a structure; returns it."""
    _REGISTRY[structure.name] = structure
    return structure


def unregister(name: str) -> None:
    """Remove a structure added by ``register`` (for callers that add one for a while)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """Every registered structure, in registration order."""
    return tuple(_REGISTRY)


def default_names() -> tuple[str, ...]:
    """The structures ``identify`` tries when none is given."""
    return tuple(s.name for s in _REGISTRY.values() if s.default)


def get(name: str) -> Structure:
    """The structure called ``name``; IdentError for an unknown one."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise IdentError(
            f"unknown model structure {name!r}, use one of {', '.join(_REGISTRY)}"
        ) from None


#: Process types tried when none is given: the thesis's lags and, for the rate dynamics of
#: a multirotor (an integrator behind the motor lag, the gyro filter and a delay), the
#: integrating types; with a zero the P2DIZ also follows the slow pendulum mode that blade
#: flapping adds near 0.1 Hz.
DEFAULT_PROCESS_TYPES = ("P1", "P2", "P2D", "P3", "P1DI", "P2DI", "P2DIZ")
#: Relative cost of fitting each default process type (measured).
_PROCESS_COST = {"P2DIZ": 10, "P3": 3, "P2DI": 3, "P2D": 3, "P2": 1, "P1DI": 1, "P1": 0.5}


def _from_arx(name: str, arx_orders: dict | None, **fixed: int) -> list[dict]:
    """The one candidate of ``name`` derived from the ARX orders: nf = na, the ARX nb and
    nk, and the noise orders ``fixed``."""
    if arx_orders is None:
        raise ValueError(f"{name} candidates are derived from ARX orders: none given")
    na, nb, nk = arx_orders["na"], arx_orders["nb"], arx_orders["nk"]
    orders = {"na": na, "nb": nb, "nf": na, "nk": nk, **fixed}
    return [{k: orders[k] for k in get(name).order_names}]


# The thesis's candidates (§5.3.6); BJ is left out by default, as the thesis found it no
# better than ARX. OE and BJ take nf = na and the ARX nb, nk; ARMAX takes nc = 1.
register(Structure(
    "arx", ("na", "nb", "nk"), ("a", "b"),
    lambda u, y, ts, o, ax: arx(u, y, ts, o["na"], o["nb"], o["nk"], axis=ax),
    default=True,
))  # fmt: skip
register(Structure(
    "armax", ("na", "nb", "nc", "nk"), ("a", "b", "c"),
    lambda u, y, ts, o, ax: armax(u, y, ts, o["na"], o["nb"], o["nc"], o["nk"], axis=ax),
    candidates=lambda a: _from_arx("armax", a, nc=1),
    uses_arx_orders=True, default=True,
))  # fmt: skip
register(Structure(
    "oe", ("nb", "nf", "nk"), ("b", "f"),
    lambda u, y, ts, o, ax: oe(u, y, ts, o["nb"], o["nf"], o["nk"], axis=ax),
    candidates=lambda a: _from_arx("oe", a),
    uses_arx_orders=True, default=True,
))  # fmt: skip
register(Structure(
    "bj", ("nb", "nc", "nd", "nf", "nk"), ("b", "c", "d", "f"),
    lambda u, y, ts, o, ax: bj(u, y, ts, o["nb"], o["nc"], o["nd"], o["nf"], o["nk"], axis=ax),
    candidates=lambda a: _from_arx("bj", a, nc=1, nd=1),
    uses_arx_orders=True,
))  # fmt: skip
register(Structure(
    "process", (), ("b", "f"),
    lambda u, y, ts, o, ax: procest(u, y, ts, o["type"], axis=ax),
    candidates=lambda a: [{"type": t} for t in DEFAULT_PROCESS_TYPES],
    default=True, cost=lambda o: _PROCESS_COST.get(o.get("type"), 1),
))  # fmt: skip


def _needs_data(name: str) -> Estimator:
    def estimate(u, y, ts, orders, axis):
        raise IdentError(f"{name} is fitted from a whole record (excitation and all)")

    return estimate


#: Transfer-function orders (poles, zeros) the frequency-domain fits try: enough for the
#: motor lag, the integrator and the slow modes blade flapping adds (the fast gyro filter
#: is taken in by the delay).
TF_CANDIDATES = ((1, 0), (2, 0), (2, 1), (3, 1), (3, 2), (4, 2), (4, 3))
#: Output-error orders (nb, nf, nk) of the two-stage method's second stage.
TWO_STAGE_CANDIDATES = ((2, 2, 1), (3, 3, 1), (4, 4, 1))


#: Validation fit (% points) a frequency-domain fit with fewer parameters may lose against
#: the best and still be chosen: a 2-pole fit of a known 2-pole plant lost 2.6 points to a
#: 3-pole one on a validation record with coloured sensor noise, and was 2.7° off the truth
#: where the 3-pole one was 5.4°.
TF_SIM_TOLERANCE = 3.0


#: Windows (s) over which the frequency-domain fits' orders are judged when one of them has
#: an unstable pole: long enough for the slow poles a verification step depends on (held
#: 1.5 s, its tail settling over seconds), one period of 0.125 Hz. Over the 2 s windows the
#: models are otherwise judged on, thesis_sim's roll took fd(3,1) or fd(2,0), whose
#: predicted steps missed the same gains' step on the simulator's truth by 1.9-3.0 points
#: (13.0 % predicted, 21.1 % flown on one campaign); over 8 s it takes fd(4,2), within
#: 0.6 points of it on seeds 1-5 of the headless campaign, and linear_sim's choice stays.
#: Roll and pitch only, the axes whose hover has that slow unstable pair: on yaw an
#: unstable candidate's slow pole is spurious (thesis_sim's plant has none there), and
#: judged over 8 s the yaw fits of thesis_sim seed 3 chose the logged input, whose
#: direct ARX was 3.6 dB off the truth.
TF_WINDOW_S = 8.0
#: ... and on the other axes, as every unstable model's fits are (``ident.pipeline``).
TF_WINDOW_OTHER_S = 2.0
TF_WINDOW_AXES = ("roll", "pitch")


def choose_by_validation(models: list[Model], val: IdData, offsets: bool = False) -> Model:
    """The fewest-parameter frequency-domain fit within :data:`TF_SIM_TOLERANCE` of the best
    validation simulation fit.

    When a candidate has an unstable pole, every candidate is judged over windows, each
    from its own initial state (``closedloop.window_fit``): a window's fit is always the
    easier one, and the candidates must meet the same measure.

    The fit's own cost rewards a candidate that fits a ripple of the estimate: on
    hexa-sitl's yaw, flown as the thesis flew it, a 4-pole fit with a nearly cancelling
    right-half-plane pair and no delay had the least cost and was 13° off the truth at
    4 Hz, beyond the 2 Hz the sweep reached; the 3-pole fit with a delay that validation
    prefers was 2° off.
    """
    from hexagcs.ident.orders import choose
    from hexagcs.ident.validate import compare

    windows = any(np.any(np.abs(m.poles()) > 1.0 + 1e-9) for m in models)
    window_s = TF_WINDOW_S if val.axis in TF_WINDOW_AXES else TF_WINDOW_OTHER_S

    def merit(m: Model) -> float:
        fit = (closedloop.window_fit(m, val.u, val.y, window_s, offsets=offsets) if windows
               else compare(m, val.u, val.y, offsets=offsets)[0])  # fmt: skip
        return fit if np.isfinite(fit) else -np.inf

    # the order selection's own rule (fewest parameters within the tolerance), on these fits
    rows = [{"n_params": m.n_params, "fit_val": merit(m), "model": m} for m in models]
    return choose(rows, "sim", TF_SIM_TOLERANCE)["model"]


def _fd_fit(data, orders, band_hz, indirect: bool) -> Model:
    if indirect:
        est = closedloop.indirect_response(data.y, data.r, data.fs, data.loop)
    else:
        est = closedloop.excitation_response(data.u, data.y, data.r, data.fs)
    est = closedloop.fit_band(est, band_hz)
    fit = closedloop.fit_tf(est.f, est.H, est.weight, orders["np"], orders["nz"],
                            hold_ts=data.Ts)  # fmt: skip
    return closedloop.tf_model(fit, data.Ts, "indirect" if indirect else "fd", data.axis, data.N)


def _two_stage(data, orders, band_hz) -> Model:
    return closedloop.two_stage(data.u, data.y, data.r, data.Ts, orders["nb"], orders["nf"],
                                orders["nk"], axis=data.axis)  # fmt: skip


register(Structure(
    "fd", ("np", "nz"), ("b", "f"), _needs_data("fd"),
    candidates=lambda a: [{"np": p, "nz": z} for p, z in TF_CANDIDATES],
    default=True, needs=("r",), fit_data=lambda d, o, b: _fd_fit(d, o, b, False),
    continuous_at=closedloop.tf_continuous_at, choose=choose_by_validation,
    method="frequency-domain fit of P_ry/P_ru, weighted by coherence",
))  # fmt: skip
register(Structure(
    "indirect", ("np", "nz"), ("b", "f"), _needs_data("indirect"),
    candidates=lambda a: [{"np": p, "nz": z} for p, z in TF_CANDIDATES],
    default=True, needs=("r", "loop"), fit_data=lambda d, o, b: _fd_fit(d, o, b, True),
    continuous_at=closedloop.tf_continuous_at, choose=choose_by_validation,
    method="indirect: closed loop r→y with the known controller taken out",
))  # fmt: skip
register(Structure(
    filtered.STRUCTURE, ("np", "nz", "fc"), ("b", "f"), filtered.whole_record_only,
    needs=("r",), continuous_at=filtered.continuous_at,
    method="frequency-domain fit of P_ry/P_ru behind the known gyro filter",
))  # fmt: skip
register(Structure(
    "twostage", ("nb", "nf", "nk"), ("b", "f"), _needs_data("twostage"),
    candidates=lambda a: [dict(zip(("nb", "nf", "nk"), o, strict=True))
                          for o in TWO_STAGE_CANDIDATES],
    default=True, needs=("r",), fit_data=_two_stage, cost=lambda o: 3.0,
    method="two-stage: output error from the projection of u on the excitation",
))  # fmt: skip
register(Structure(
    "greybox", (), ("b", "f"), _needs_data("greybox"), needs=("r",),
    method="grey box: the autopilot's known lags, gain and delay fitted to P_ry/P_ru",
))  # fmt: skip
