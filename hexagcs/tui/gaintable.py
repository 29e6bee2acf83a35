"""The tuning screen's gains: what the vehicle had, what is typed, what it read back.

Pure bookkeeping, no I/O: :class:`GainTable` holds one :class:`Gain` per loop term and
axis, named by the vehicle's profile (``rate_gain_names`` for the rate loop's P, I, D and
feed-forward of (4.3)–(4.5), ``angle_gain_names`` for the angle loop's P of (4.6)–(4.8)).
The screen nudges and types values into it, uploads :meth:`GainTable.pending` and writes
what the vehicle read back into it.

Roll and pitch can be locked together: a change of one then changes the other by the same
factor, so the ratio between the two axes (their inertias differ) stays as it was.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from hexagcs.errors import HexaError
from hexagcs.params import same_value

AXES = ("roll", "pitch", "yaw")
#: Rate-loop terms shown, in order (those the profile names).
RATE_TERMS = ("p", "i", "d", "ff", "k")
ANGLE_TERMS = ("p",)
#: Step sizes, as shares of the value a gain had when the screen opened.
STEPS = (0.01, 0.02, 0.05, 0.1, 0.2)
DEFAULT_STEP = 0.05
PARTNER = {"roll": "pitch", "pitch": "roll"}
CSV_HEADER = ("axis", "loop", "term", "parameter", "opened", "value", "vehicle")


@dataclass
class Gain:
    """One gain of one loop of one axis.

    Attributes
    ----------
    axis, loop, term : str
        ``"roll"``, ``"rate"`` or ``"angle"``, ``"p"`` (``"i"``, ``"d"``, ``"ff"``, ``"k"``).
    name : str
        The vehicle's parameter.
    opened : float
        Its value when the screen opened (what revert goes back to).
    value : float
        The value shown and uploaded next.
    vehicle : float
        What the vehicle last reported (nan before the first read).
    """

    axis: str
    loop: str
    term: str
    name: str
    opened: float
    value: float
    vehicle: float = math.nan

    @property
    def key(self) -> tuple[str, str]:
        """(loop, term): the same gain on another axis has the same key."""
        return self.loop, self.term

    @property
    def pending(self) -> bool:
        """The value shown is not the one the vehicle has."""
        return not (math.isfinite(self.vehicle) and same_value(self.vehicle, self.value))


def gain_names(profile, axis: str) -> list[tuple[str, str, str]]:
    """(loop, term, parameter) of ``axis`` as ``profile`` names them, rate loop first.

    A profile without rate gain names (no tuning support) gives none for the rate loop;
    one without angle names gives none for the angle loop.
    """
    out: list[tuple[str, str, str]] = []
    try:
        rate = profile.rate_gain_names(axis).names()
    except HexaError:
        rate = {}
    out += [("rate", t, rate[t]) for t in RATE_TERMS if t in rate]
    angle = profile.angle_gain_names(axis)
    out += [("angle", t, angle[t]) for t in ANGLE_TERMS if t in angle]
    return out


class GainTable:
    """The gains of every axis; see the module docstring.

    Parameters
    ----------
    gains : iterable of Gain
        As :meth:`from_values` builds them.
    """

    def __init__(self, gains: Iterable[Gain]) -> None:
        self.gains = list(gains)
        self.locked = False
        self.step = DEFAULT_STEP

    @classmethod
    def from_values(cls, names: Iterable[tuple[str, str, str, str]], values: Mapping[str, float]):
        """Gains from (axis, loop, term, parameter) and the vehicle's values by parameter
        (a parameter missing from ``values`` is left out)."""
        gains = []
        for axis, loop, term, name in names:
            if name in values:
                v = float(values[name])
                gains.append(Gain(axis, loop, term, name, v, v, v))
        return cls(gains)

    # -- lookup ------------------------------------------------------------------------

    def axis(self, axis: str) -> list[Gain]:
        """The gains of ``axis`` in display order."""
        return [g for g in self.gains if g.axis == axis]

    def find(self, axis: str, key: tuple[str, str]) -> Gain | None:
        for g in self.gains:
            if g.axis == axis and g.key == key:
                return g
        return None

    def by_name(self, name: str) -> Gain | None:
        for g in self.gains:
            if g.name == name:
                return g
        return None

    # -- edits -------------------------------------------------------------------------

    def cycle_step(self) -> float:
        """The next step size (wrapping round); returns it."""
        i = STEPS.index(self.step) if self.step in STEPS else -1
        self.step = STEPS[(i + 1) % len(STEPS)]
        return self.step

    def nudge(self, gain: Gain, direction: int) -> list[Gain]:
        """Move ``gain`` up (+1) or down (−1) by the step (a share of its opened value),
        never below 0; returns the gains changed (with a locked partner).

        Raises
        ------
        ValueError
            For a gain that opened at 0: a share of it is no step (type a value).
        """
        if gain.opened == 0.0:
            raise ValueError(f"{gain.name} opened at 0: type a value for it (Enter)")
        return self.set_value(gain, gain.value + direction * self.step * abs(gain.opened))

    def set_value(self, gain: Gain, value: float) -> list[Gain]:
        """Set ``gain`` to ``value``; with the lock on, its roll/pitch partner changes by
        the same factor (to the same value where the old one was 0). Returns the gains
        changed.

        Raises
        ------
        ValueError
            For a negative or non-finite value.
        """
        value = float(value)
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"{gain.name}: a gain must be a finite number ≥ 0, not {value:g}")
        old, gain.value = gain.value, value
        changed = [gain]
        partner = self.partner(gain)
        if partner is not None:
            partner.value = partner.value * (value / old) if old > 0.0 else value
            changed.append(partner)
        return changed

    def partner(self, gain: Gain) -> Gain | None:
        """The gain locked to ``gain`` (the same term on the other of roll and pitch)."""
        if not self.locked or gain.axis not in PARTNER:
            return None
        return self.find(PARTNER[gain.axis], gain.key)

    def revert(self) -> None:
        """Every value back to the one the screen opened with."""
        for g in self.gains:
            g.value = g.opened

    # -- vehicle -----------------------------------------------------------------------

    def pending(self) -> dict[str, float]:
        """Parameter → value of the gains whose value the vehicle does not have."""
        return {g.name: g.value for g in self.gains if g.pending}

    def read_back(self, values: Mapping[str, float]) -> list[str]:
        """Record what the vehicle reports; returns the parameters whose report differs
        from the value shown."""
        differ = []
        for name, v in values.items():
            g = self.by_name(name)
            if g is not None:
                g.vehicle = float(v)
                if g.pending:
                    differ.append(name)
        return differ

    def values(self) -> dict[str, float]:
        """Parameter → value shown, for a ``.param`` file."""
        return {g.name: g.value for g in self.gains}

    def csv_rows(self) -> list[tuple[str, ...]]:
        """The table as text rows under :data:`CSV_HEADER`."""
        return [
            (
                g.axis,
                g.loop,
                g.term,
                g.name,
                f"{g.opened:.7g}",
                f"{g.value:.7g}",
                f"{g.vehicle:.7g}",
            )
            for g in self.gains
        ]
