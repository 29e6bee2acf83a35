"""Drawn vehicles: one parameter set per draw, each re-creatable from (seed, index) alone.

Draw ``i`` of a run with seed ``s`` takes its random numbers from a generator seeded with
``[s, i]``, never from a stream shared with other draws. Its values therefore do not depend
on how many draws there are, on how they were split into chunks, or on which machine flew
them, and ``hexagcs sim --draw s:i`` flies exactly that vehicle again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hexagcs.robust.spec import VaryItem


@dataclass(frozen=True)
class Draw:
    """One drawn vehicle.

    Attributes
    ----------
    index : int
        Position in the run (0 is the nominal vehicle, drawn nothing).
    seed : int
        The run's seed; ``(seed, index)`` re-creates the draw.
    sim_seed : int
        Seed of the flight's own randomness (sensor noise, bias, turbulence).
    values : dict
        The drawn parameter values (SI), only those the spec varies.
    """

    index: int
    seed: int
    sim_seed: int
    values: dict[str, float] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{self.seed}:{self.index}"


def _clip(name: str, value: float) -> float:
    from sitl.params import registry

    decl = _DECL.get(name)
    if decl is None:
        _DECL.update({p.name: p for p in registry()})
        decl = _DECL[name]
    return float(min(max(value, decl.min), decl.max))


_DECL: dict = {}


def draw(items: Sequence[VaryItem], nominal: Mapping[str, float], seed: int, index: int) -> Draw:
    """Draw ``index`` of run ``seed``.

    Index 0 is the nominal vehicle: it varies nothing, so every run also flies the vehicle
    the gains were designed for. Drawn values are cut to the parameter's declared range.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    sim_seed = int(rng.integers(0, 2**31 - 1))
    if index == 0:
        return Draw(index, seed, sim_seed, {})
    values: dict[str, float] = {}
    for item in items:
        if item.scale:
            factor = item.dist.sample(rng, 1.0)
            for name in item.params:
                values[name] = _clip(name, nominal[name] * factor)
        else:
            for name in item.params:
                values[name] = _clip(name, item.dist.sample(rng, nominal[name]))
    return Draw(index, seed, sim_seed, values)


def parse_label(text: str) -> tuple[int, int]:
    """``SEED:INDEX`` of ``hexagcs sim --draw``."""
    from hexagcs.errors import UsageError

    try:
        seed, index = (int(v) for v in text.split(":"))
    except ValueError:
        raise UsageError(f"--draw {text!r}: expected SEED:INDEX, e.g. 7:1234") from None
    if index < 0:
        raise UsageError(f"--draw {text!r}: the index is not negative")
    return seed, index
