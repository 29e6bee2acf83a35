"""Where the angle design's model can be trusted: the angle loop's band, the identified
model against the one designed on there (:func:`model_agreement`), and the campaign's
excitation against it (:func:`below_excitation`).

The angle P of :mod:`hexagcs.tune.angle_stage` is designed on a closed rate loop whose
plant is a model; around the angle loop's crossover that model decides the step. Where two
models the design could use part there, the P is designed for
:data:`UNTRUSTED_OVERSHOOT_PCT` instead, with a warning that says which campaign would
identify the plant there; where the campaign did not excite the plant there, the design
is marked extrapolated and its prediction is no promise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hexagcs.tune.angle import AngleDesign
from hexagcs.tune.plant import Plant

#: The angle loop's band: from its crossover divided by this to the crossover times it.
#: Where the design fell back to the reduction, the identified model and the reduction must
#: agree there within :data:`TRUST_DB` and :data:`TRUST_DEG`; where they do not, the model
#: is not trusted where the angle loop crosses and the P is designed for
#: :data:`UNTRUSTED_OVERSHOOT_PCT` (more phase margin for what the models disagree on).
TRUST_BAND = 2.0
TRUST_DB = 2.0
TRUST_DEG = 20.0
UNTRUSTED_OVERSHOOT_PCT = 2.0
#: Relative resolution of the angle P search: the parameter is set to a few digits.
RTOL = 5e-3


def plant_key(plant: Mapping[str, Any]) -> tuple:
    """A continuous plant mapping as a hashable key, to tell two plants apart."""
    return tuple(
        tuple(np.round(np.atleast_1d(np.asarray(plant[k], float)), 12)) for k in ("num", "den")
    ) + (round(float(plant.get("delay", 0.0)), 12),)


def model_agreement(model: Plant, design: Plant, crossover: float) -> dict[str, Any]:
    """How far ``design`` (the plant the angle P was designed on) differs from ``model``
    (the identified one) over the angle loop's band, ``crossover`` / :data:`TRUST_BAND`
    to ``crossover`` × :data:`TRUST_BAND` (rad/s): the largest magnitude (dB) and phase
    (deg) differences, and whether they are within :data:`TRUST_DB` and :data:`TRUST_DEG`."""
    lo, hi = crossover / TRUST_BAND, crossover * TRUST_BAND
    w = np.geomspace(lo, hi, 60)
    ratio = np.asarray(design.freqresp(w)) / np.asarray(model.freqresp(w))
    mag = float(np.max(np.abs(20.0 * np.log10(np.abs(ratio)))))
    phase = float(np.max(np.abs(np.degrees(np.angle(ratio)))))
    return {
        "band_rad_s": [lo, hi],
        "mag_db": mag,
        "phase_deg": phase,
        "trusted": bool(mag <= TRUST_DB and phase <= TRUST_DEG),
    }


def below_excitation(
    out: Any,
    d: AngleDesign,
    excited_from_hz: float | None,
) -> None:
    """Mark the angle design ``d`` of ``out`` as extrapolated where the angle loop's band
    (its crossover / :data:`TRUST_BAND` up, as :func:`model_agreement` judges it) reaches
    below ``excited_from_hz``: there the model was not excited, and the slow dynamics it
    misses decide the step's tail, so its predicted step is no promise. The P is kept: a
    slower angle loop is no safer against a slow unstable pair. On hexa-sitl the robust
    gate's slow fallback designs put the angle loop at 0.26 and 0.33 Hz under a campaign
    whose chirp started at 0.3 Hz: the models' slow poles predicted a 4 % creep past the
    target, where the vehicle, with its slow unstable pair (0.43 ± 0.79j rad/s), flew
    0-1.8 %; designed for 2 % instead, the P was so low that a step sagged short of 90 % of
    its target and the verification failed.

    ``out`` is the :class:`hexagcs.tune.angle_stage.AngleAxis` being designed: its
    ``trust`` records the band's bottom, the crossover and ``extrapolated``, its
    ``warnings`` say which chirp start would identify the plant there."""
    if excited_from_hz is None or excited_from_hz <= 0.0:
        return
    w_lo = 2.0 * math.pi * excited_from_hz
    extrapolated = bool(d.crossover / TRUST_BAND < w_lo)
    out.trust.update(
        excited_from_rad_s=w_lo, crossover_rad_s=d.crossover, extrapolated=extrapolated
    )
    if not extrapolated:
        return
    out.warnings.append(
        f"{out.axis}: the angle loop crosses at {d.crossover / (2 * math.pi):.2g} Hz, its "
        f"band reaching below the campaign's lowest excitation ({excited_from_hz:.2g} Hz), "
        "where the model is extrapolated: the angle step's prediction is no promise there; "
        f"a campaign whose chirps start at {d.crossover / (2 * math.pi) / TRUST_BAND:.2g} Hz "
        "identifies the plant there"
    )
