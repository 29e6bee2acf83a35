"""Which identification manoeuvres a campaign flies again because its log dropped their
records, and which flight of each the campaign keeps.

An autopilot whose log buffer fills (a slow SD card, a SITL far faster than real time or
on a loaded machine) drops stretches of its loop-rate records; the datasets interpolate
across them (``recorded`` is 0 there, :func:`hexagcs.campaigns.datasets.recorded_mask`).
A model fitted to a chirp of which the log kept half describes the straight lines drawn
across the holes as much as the flight. A campaign therefore flies every estimation and
validation manoeuvre whose dataset's recorded share is under :data:`RECORDED_MIN` again,
in a follow-up flight of only those manoeuvres, up to :data:`REFLIGHTS` times, and keeps
the flight whose log kept most of it (:func:`keep_best`). Pure functions; the flying is
:func:`hexagcs.campaigns.runner.run_campaign`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Lowest share of a dataset's samples on log records that is used as flown. ArduCopter's
#: SITL at speedup 10 keeps 65-85 % of its loop-rate records even on a quiet machine, in
#: every flight alike: three design_vs_flight campaigns whose chirps kept that much (each
#: flown three times under a 90 % threshold, to no gain) flew within 1.8 points and 6 % of
#: their predicted steps; one whose roll chirps kept 47 % missed by 11.1 points
#: (docs/arducopter.md). Under 60 % a chirp is more drawn-in line than flight.
RECORDED_MIN = 0.60

#: Flights of a holed manoeuvre after its first. Holes that come from the log's medium or
#: from a SITL too fast for it come back in every flight: two more tell those apart from a
#: passing load, and a campaign does not fly on for long where they cannot be avoided.
REFLIGHTS = 2

#: The manoeuvres whose records a model is fitted or judged on.
USES = ("estimation", "validation")


def recorded_share(recorded: Sequence[float] | np.ndarray) -> float:
    """Share (0…1) of a dataset's samples that stand on log records (``recorded`` = 1).

    An empty dataset has none recorded (0).
    """
    r = np.asarray(recorded, dtype=float)
    return float(np.mean(r >= 0.5)) if r.size else 0.0


def best_flight(shares: Sequence[float]) -> int:
    """Index of the flight whose dataset kept the largest recorded share, the earliest
    among equals (the flight the mission flew in its own order)."""
    if not len(shares):
        raise ValueError("no flight to choose from")
    return int(np.argmax(np.asarray(shares, dtype=float)))


def to_fly_again(
    shares: Mapping[str, Sequence[float]],
    min_share: float = RECORDED_MIN,
    reflights: int = REFLIGHTS,
) -> list[str]:
    """The manoeuvres to fly again: those whose best flight so far kept under
    ``min_share`` of its records and that flew fewer than ``1 + reflights`` times.

    Parameters
    ----------
    shares : mapping of str to sequence of float
        Per manoeuvre, the recorded share of its dataset in each flight that flew it
        (:func:`recorded_share`), in flight order.
    min_share : float
        Share under which a dataset counts as holed (:data:`RECORDED_MIN`).
    reflights : int
        Most flights after the first (:data:`REFLIGHTS`).
    """
    return [
        name
        for name, s in shares.items()
        if len(s) and max(s) < min_share and len(s) < 1 + reflights
    ]


def still_holed(
    shares: Mapping[str, Sequence[float]],
    min_share: float = RECORDED_MIN,
    reflights: int = REFLIGHTS,
) -> list[str]:
    """The manoeuvres holed in every flight they may fly: each flew ``1 + reflights``
    times and kept under ``min_share`` of its records in the best of them."""
    return [
        name
        for name, s in shares.items()
        if len(s) and max(s) < min_share and len(s) >= 1 + reflights
    ]


def holed_warning(name: str, shares: Sequence[float], min_share: float = RECORDED_MIN) -> str:
    """What the campaign's result says of a manoeuvre ``name`` whose every flight's log
    dropped more than ``1 - min_share`` of its records, and what to do."""
    kept = ", ".join(f"{100 * s:.0f} %" for s in shares)
    return (
        f"{name}: the log kept {kept} of its records in {len(shares)} flight(s), under "
        f"{100 * min_share:.0f} %; its dataset is interpolated across the holes and a model "
        "fitted to it need not describe the flight. Log fewer messages (LOG_BITMASK), fly a "
        "SITL slower (a lower --speedup) or log to a faster medium, and fly the campaign again"
    )


@dataclass(frozen=True)
class Kept:
    """Which flight of each manoeuvre a campaign keeps: ``kept`` maps a manoeuvre to the
    index of its kept flight among ``flights`` (the campaign's flight numbers that flew it,
    in order), ``shares`` to each of those flights' recorded share."""

    flights: dict[str, list[int]]
    shares: dict[str, list[float]]
    kept: dict[str, int]

    def kept_flight(self, name: str) -> int:
        """The flight number kept of manoeuvre ``name``."""
        return self.flights[name][self.kept[name]]

    def record(self) -> dict[str, dict]:
        """The manifest's ``records``: per manoeuvre each flight's recorded share and the
        flight kept."""
        return {
            name: {
                "flights": [
                    {"flight": f, "recorded": round(s, 4)}
                    for f, s in zip(self.flights[name], self.shares[name], strict=True)
                ],
                "kept": self.kept_flight(name),
            }
            for name in self.flights
        }


def keep_best(flown: Sequence[tuple[int, str, float]]) -> Kept:
    """Choose, per manoeuvre, the flight whose dataset kept most of its records.

    ``flown``: (flight number, manoeuvre, recorded share) of every dataset cut, in flight
    order. A manoeuvre flown once keeps that flight.
    """
    flights: dict[str, list[int]] = {}
    shares: dict[str, list[float]] = {}
    for number, name, share in flown:
        flights.setdefault(name, []).append(number)
        shares.setdefault(name, []).append(float(share))
    return Kept(flights, shares, {name: best_flight(s) for name, s in shares.items()})


def kept_share(record: Mapping) -> float:
    """The recorded share of the kept flight in one entry of the manifest's ``records``."""
    return next(f["recorded"] for f in record["flights"] if f["flight"] == record["kept"])


def shares_of(records: Mapping[str, Mapping]) -> dict[str, list[float]]:
    """Per manoeuvre, each flight's recorded share, from the manifest's ``records``."""
    return {n: [f["recorded"] for f in r["flights"]] for n, r in records.items()}


def holed_warnings(
    records: Mapping[str, Mapping], reflights: int = REFLIGHTS, min_share: float = RECORDED_MIN
) -> list[str]:
    """A :func:`holed_warning` for every manoeuvre of the manifest's ``records`` that
    stayed under ``min_share`` in all the flights it may fly (:func:`still_holed`)."""
    shares = shares_of(records)
    held = still_holed(shares, min_share=min_share, reflights=reflights)
    return [holed_warning(n, shares[n], min_share) for n in held]
