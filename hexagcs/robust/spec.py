"""What varies between the drawn vehicles: names, distributions and the default spread.

A spec is a set of ``NAME=DISTRIBUTION`` items, written on the command line as
``--vary "mass=±10%; esc_delay=uniform(2ms,15ms)"`` or in a TOML file (``[vary]`` table
of strings). NAME is a friendly name of :data:`QUANTITIES` (``mass``, ``inertia``,
``kt``…) or any ``SIM_*`` parameter of the vehicle. A DISTRIBUTION is

* ``±P%``: uniform within P % of the nominal value;
* ``uniform(LO,HI)``, ``loguniform(LO,HI)``: between the two bounds;
* ``normal(MEAN,SD)``: Gaussian, cut to the parameter's declared range;
* ``const(V)``: one value for every draw;

where each number may carry ``%`` (of the nominal value, so ``uniform(90%,110%)`` is
``±10%``) or a unit suffix ``ms`` (milliseconds). Values are SI otherwise. A friendly
quantity that stands for several parameters (``inertia``: SIM_IXX, SIM_IYY, SIM_IZZ)
draws one independent value per parameter; ``noise`` scales every sensor noise by one
factor. The default spread, :data:`DEFAULT_SPEC`, is written out in docs/robust.md.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexagcs.errors import UsageError


@dataclass(frozen=True)
class Quantity:
    """A physical quantity of the vehicle and the parameters that carry it.

    Attributes
    ----------
    name : str
        Friendly name used in specs.
    params : tuple of str
        Vehicle parameters it sets.
    scale : bool
        True: the drawn value is a factor on each parameter's nominal value (one factor
        for all of them); False: the value itself, in the parameter's units, is drawn
        for each parameter independently.
    doc : str
        What it means, for the docs and ``--help``.
    """

    name: str
    params: tuple[str, ...]
    scale: bool
    doc: str


QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in (
        Quantity("mass", ("SIM_MASS",), False, "take-off mass m, kg"),
        Quantity(
            "inertia",
            ("SIM_IXX", "SIM_IYY", "SIM_IZZ"),
            False,
            "moments of inertia, kg·m², each axis drawn on its own",
        ),
        Quantity("arm", ("SIM_ARM_LEN",), False, "arm length l, m"),
        Quantity("kt", ("SIM_PROP_CT",), False, "thrust coefficient C_T (so kT, (3.31))"),
        Quantity("kq", ("SIM_PROP_CQ",), False, "torque coefficient C_Q (so kQ, (3.32))"),
        Quantity(
            "motor_tau",
            ("SIM_MOT_IP",),
            False,
            "rotor inertia I_P, which sets the motor time constant of (3.33) in proportion",
        ),
        Quantity("esc_delay", ("SIM_ESC_DELAY",), False, "propulsion transport delay, s"),
        Quantity(
            "noise",
            ("SIM_GYR_RND", "SIM_ACC_RND", "SIM_BARO_RND", "SIM_MAG_RND"),
            True,
            "one factor on every sensor noise level",
        ),
        Quantity("wind", ("SIM_WIND_SPD",), False, "steady wind speed, m/s"),
        Quantity("wind_dir", ("SIM_WIND_DIR",), False, "direction the wind blows from, deg"),
        Quantity("turbulence", ("SIM_WIND_TURB",), False, "turbulence per axis, m/s (1 σ)"),
    )
}

#: The spread drawn when the user gives none. Identification pins the rate dynamics of the
#: vehicle it flew to a few per cent, so this is the variation between that flight and the
#: next ones: payload and battery (mass, inertia), props and motors from the same batch
#: (kT, kQ, motor time constant), ESC timing, sensor noise and the weather.
DEFAULT_SPEC = (
    "mass=±10%; inertia=±10%; arm=±2%; kt=±5%; kq=±5%; motor_tau=±10%; "
    "esc_delay=uniform(4ms,8ms); noise=uniform(50%,200%); wind=uniform(0,3); "
    "wind_dir=uniform(0,360); turbulence=uniform(0,0.5)"
)

KINDS = ("uniform", "loguniform", "normal", "const")
_NUMBER = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(%|ms)?$")
_CALL = re.compile(r"^([a-z]+)\s*\((.*)\)$")
_PLUSMINUS = re.compile(r"^(?:±|\+-|\+/-)\s*(.+?)\s*%$")


@dataclass(frozen=True)
class Distribution:
    """One drawn quantity: ``kind`` with its two arguments in SI or as factors.

    ``relative`` means the arguments are fractions of the nominal value (1.0 = nominal).
    """

    kind: str
    a: float
    b: float
    relative: bool

    def sample(self, rng: np.random.Generator, nominal: float) -> float:
        """One value, given the parameter's nominal value."""
        scale = nominal if self.relative else 1.0
        a, b = self.a * scale, self.b * scale
        if self.kind == "const":
            return a
        if self.kind == "uniform":
            return float(rng.uniform(a, b))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a), math.log(b))))
        return float(rng.normal(a, b))


@dataclass(frozen=True)
class VaryItem:
    """``quantity`` (friendly) or a single parameter, and how it is drawn."""

    name: str
    params: tuple[str, ...]
    scale: bool
    dist: Distribution


def _number(text: str, where: str) -> tuple[float, bool]:
    m = _NUMBER.match(text.strip())
    if not m:
        raise UsageError(f"{where}: {text.strip()!r} is not a number")
    value = float(m.group(1))
    if not math.isfinite(value):
        raise UsageError(f"{where}: {text.strip()!r} is not finite")
    unit = m.group(2)
    if unit == "%":
        return value / 100.0, True
    if unit == "ms":
        return value / 1000.0, False
    return value, False


def parse_distribution(text: str, where: str) -> Distribution:
    """A :class:`Distribution` from its spec text (see the module doc)."""
    text = text.strip()
    pm = _PLUSMINUS.match(text)
    if pm:
        p, _ = _number(pm.group(1), where)
        if not 0 <= p < 100:
            raise UsageError(f"{where}: ±{p:g}% must lie in [0, 100)")
        return Distribution("uniform", 1.0 - p / 100.0, 1.0 + p / 100.0, True)
    m = _CALL.match(text)
    if not m or m.group(1) not in KINDS:
        raise UsageError(
            f"{where}: {text!r} is not a distribution (±P%, {', '.join(k + '(…)' for k in KINDS)})"
        )
    kind = m.group(1)
    args = [a for a in m.group(2).split(",") if a.strip()]
    want = 1 if kind == "const" else 2
    if len(args) != want:
        raise UsageError(f"{where}: {kind} takes {want} argument{'s' * (want > 1)}")
    parsed = [_number(a, where) for a in args]
    rel = {r for _, r in parsed}
    if len(rel) > 1:
        raise UsageError(f"{where}: mix of % and absolute arguments")
    a = parsed[0][0]
    b = parsed[1][0] if want == 2 else a
    relative = rel.pop()
    if kind in ("uniform", "loguniform") and not a <= b:
        raise UsageError(f"{where}: lower bound above the upper one")
    if kind == "loguniform" and a <= 0:
        raise UsageError(f"{where}: loguniform needs positive bounds")
    if kind == "normal" and b < 0:
        raise UsageError(f"{where}: negative standard deviation")
    return Distribution(kind, a, b, relative)


def _item(name: str, dist_text: str, where: str, known: Mapping[str, object]) -> VaryItem:
    name = name.strip()
    dist = parse_distribution(dist_text, f"{where}: {name}")
    if name in QUANTITIES:
        q = QUANTITIES[name]
        return VaryItem(name, q.params, q.scale, dist)
    if name in known:
        return VaryItem(name, (name,), False, dist)
    names = ", ".join(QUANTITIES)
    raise UsageError(f"{where}: unknown quantity {name!r} (one of {names}, or a SIM_* parameter)")


def parse_spec(text: str, where: str = "--vary") -> list[VaryItem]:
    """Items of a ``NAME=DIST; NAME=DIST`` spec (an empty text draws nothing)."""
    from sitl.params import registry

    known = {p.name: p for p in registry() if p.name.startswith("SIM_")}
    items = []
    seen: set[str] = set()
    for part in re.split(r"[;\n]", text):
        if not part.strip():
            continue
        if "=" not in part:
            raise UsageError(f"{where}: {part.strip()!r} is not NAME=DISTRIBUTION")
        name, dist = part.split("=", 1)
        item = _item(name, dist, where, known)
        if seen & set(item.params):
            raise UsageError(f"{where}: {name.strip()} is given twice")
        seen |= set(item.params)
        items.append(item)
    return items


def load_spec(arg: str | None) -> tuple[list[VaryItem], str]:
    """The spec of ``--vary``: a spec text, a TOML file with a ``[vary]`` table, or the
    default. Returns the items and the text they came from (for the summary)."""
    if arg is None:
        return parse_spec(DEFAULT_SPEC, "default spec"), DEFAULT_SPEC
    path = Path(arg)
    if path.suffix == ".toml" or path.is_file():
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise UsageError(f"{path}: {exc}") from exc
        table = doc.get("vary")
        if not isinstance(table, dict):
            raise UsageError(f"{path}: no [vary] table")
        text = "; ".join(f"{k}={v}" for k, v in table.items())
        return parse_spec(text, str(path)), text
    return parse_spec(arg), arg
