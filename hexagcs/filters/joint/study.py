"""What the joint design takes in: one flight's gyro as the analysis found it
(:class:`NoiseStudy`), each axis as designed on the current filters (:class:`AxisInput`),
and the hover batches its D-term noise is read from (clear of the flight's manoeuvres).
Everything here is pure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hexagcs.filters import analysis
from hexagcs.filters.dterm.noise import dterm_noise
from hexagcs.filters.filterset import FilterSet
from hexagcs.filters.logdata import GyroBatch

#: A batch this long (s) after a manoeuvre's end still shows it (the vehicle settling).
SETTLE_AFTER_S = 1.0


@dataclass(frozen=True)
class NoiseStudy:
    """What one flight's gyro says, as :func:`hexagcs.filters.report.analyse` found it.

    Attributes
    ----------
    study : ThrottleStudy
        Spectra, peaks and motor harmonics per throttle bin.
    current : FilterSet
        The vehicle's filters (of one axis; the gyro filters are every axis's).
    pre : list of dict
        Per bin and peak: frequency, kind, pre-filter level (:func:`analysis.pre_levels`).
    floor_db, hover : float
        The hover spectrum's floor and the hover throttle.
    measured_pre : bool
        The log had pre-filter gyro (else levels are estimates).
    design_notch : bool
        The gyro was logged at the filters' rate, so a notch may be designed from it.
    hover_batches : list of GyroBatch
        The hover's batches (pre-filter where the log has them).
    throttles : list of ndarray
        The logged throttle at each sample of each hover batch.
    dropped : str
        What the logger's dropped messages did to the gyro and what to set instead (the
        filter model's warning; empty when it dropped none that mattered).
    """

    study: Any
    current: FilterSet
    pre: list[dict]
    floor_db: float
    hover: float
    measured_pre: bool
    design_notch: bool
    hover_batches: list[GyroBatch] = field(repr=False)
    throttles: list[np.ndarray] = field(repr=False)
    dropped: str = ""
    quiet: list[int] | None = field(default=None, repr=False)
    post_quiet: list[GyroBatch] = field(default_factory=list, repr=False)

    @classmethod
    def from_analysis(cls, work: Mapping[str, Any],
                      windows: Sequence[tuple[float, float]] = ()) -> NoiseStudy:  # fmt: skip
        """From the ``work`` of :func:`hexagcs.filters.report.analyse`; ``windows``: the
        (start, end) times (s) of the flight's manoeuvres, whose motion the D-term noise
        leaves out (:func:`clear_of`)."""
        g = work["g"]
        batches = list(work["hover_batches"])
        kept = clear_of(batches, windows)
        post = g.post()
        return cls(
            study=work["study"], current=work["current"], pre=list(work["pre"]),
            floor_db=float(work["floor_db"]), hover=float(work["hover"]),
            measured_pre=bool(work["measured_pre"]), design_notch=bool(work["design_notch"]),
            hover_batches=batches, throttles=[analysis.batch_throttle(g, b) for b in batches],
            dropped=g.model.dropped_warning(g.dropped, g.source) if g.dropped else "",
            quiet=[i for i, b in enumerate(batches) if any(b is k for k in kept)],
            post_quiet=clear_of(hover_post(g, float(work["hover"]), post), windows),
        )  # fmt: skip

    @property
    def noise_batches(self) -> list[tuple[GyroBatch, np.ndarray]]:
        """The hover batches the D-term noise is predicted from, with their throttles:
        those clear of the manoeuvres (all where none was said)."""
        idx = range(len(self.hover_batches)) if self.quiet is None else self.quiet
        return [(self.hover_batches[i], self.throttles[i]) for i in idx]


def clear_of(batches: list, windows: Sequence[tuple[float, float]]) -> list:
    """The batches that overlap no window (nor the :data:`SETTLE_AFTER_S` after one); all of
    them where fewer than two would be left."""
    kept = [
        b
        for b in batches
        if not any(b.t0 < end + SETTLE_AFTER_S and b.t1 > start for start, end in windows)
    ]
    return kept if len(kept) >= 2 else batches


def hover_post(g: Any, hover: float, post: list | None = None) -> list:
    """The log's post-filter batches at the hover throttle (within a fifth of it; all
    where none is or the throttle is not logged), their rotors steady at the hover's
    speed where the log has it (:meth:`~hexagcs.filters.logdata.GyroLog.steady_rotors`)."""
    post = g.post() if post is None else post
    if not post or g.throttle is None:
        return g.steady_rotors(post, 0.2) if post else post
    thr = np.array([g.throttle_of(b) for b in post])
    near = [b for b, t in zip(post, thr, strict=True) if abs(t - hover) <= 0.2 * hover] or post
    return g.steady_rotors(near, 0.2)


@dataclass
class AxisInput:
    """One axis as designed on the current filters.

    ``model``: the identified model (``hexagcs.ident.model.Model``) the gains were designed
    on; ``tune``: that design (:class:`hexagcs.tune.design.AxisTune`, with its controller);
    ``how``: what :func:`hexagcs.tune.pipeline.tune_from_models` took besides (autopilot,
    settings, overshoot_max).
    """

    model: Any
    tune: Any
    how: dict[str, Any] = field(default_factory=dict)
    #: The vehicle's current KD and the controller it flies with its current gains (None:
    #: not known; the trade of the D term's noise then has no reference).
    current_kd: float | None = None
    current_controller: Any = None


def filtered_hover(noise: NoiseStudy, fset: FilterSet) -> list[np.ndarray]:
    """The hover batches clear of the manoeuvres (:attr:`NoiseStudy.noise_batches`)
    through ``fset``'s gyro filters (n x 3 each)."""
    return [analysis.filter_batch(fset, b, thr).xyz for b, thr in noise.noise_batches]


def measured_dterm(noise: NoiseStudy, fset: FilterSet, kd: float, axis: str) -> float | None:
    """The D term's noise the vehicle's filters ``fset`` and ``kd`` gave in the hover: that
    of the logged post-filter gyro clear of the manoeuvres (None without one)."""
    post = noise.post_quiet
    if not post:
        return None
    fs = float(np.median([b.fs for b in post]))
    return dterm_noise([b.xyz for b in post], fs, fset.with_rates(fs), kd, axis)
