"""How close identification comes to the truth: a campaign's chosen models scored.

The simulator knows its exact hover dynamics (``sitl.model.linearize``); a campaign of it
carries them in its manifest. :func:`score_campaign` identifies each axis as
``hexagcs ident`` and ``hexagcs autotune`` do and measures the chosen model's largest
magnitude and phase error against the truth over :data:`SCORE_BAND_HZ`, with its
validation fit. :data:`GOALS` are the goals of identification fidelity.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

#: The band models are scored over (Hz): where the attitude loops cross over.
SCORE_BAND_HZ = (0.3, 4.0)
#: Largest magnitude (dB) and phase (°) errors per axis, and the least validation fit (%).
GOALS = {"roll": (1.0, 5.0), "pitch": (1.0, 5.0), "yaw": (2.0, 10.0)}
MIN_FIT_GOAL = 90.0


@dataclass(frozen=True)
class AxisScore:
    """The chosen model of one axis against the truth.

    Attributes
    ----------
    model, method
        Its name and identification method.
    fit
        Its validation simulation fit, % (over windows for a diverging model).
    mag_db, phase_deg
        Largest |error| over :data:`SCORE_BAND_HZ`.
    reason
        Why it was chosen.
    """

    model: str
    method: str
    fit: float
    mag_db: float
    phase_deg: float
    reason: str

    def meets(self, axis: str) -> bool:
        """Within :data:`GOALS` and :data:`MIN_FIT_GOAL`."""
        mag, ph = GOALS[axis]
        return self.mag_db <= mag and self.phase_deg <= ph and self.fit >= MIN_FIT_GOAL

    def as_dict(self) -> dict:
        return asdict(self)


def score_campaign(campaign_dir: str | Path, **identify_kw) -> dict[str, AxisScore]:
    """Identify every axis of a campaign directory with a truth and score its chosen model.

    ``identify_kw`` go to :func:`hexagcs.ident.identify` (default: what autotune uses).
    """
    from hexagcs.ident.datafiles import read_campaign
    from hexagcs.ident.errors import IdentError
    from hexagcs.ident.pipeline import identify
    from hexagcs.ident.truth import compare_to_truth

    sets, truths = read_campaign(campaign_dir)
    out = {}
    for axis, (est, val) in sets.items():
        truth = truths.get(axis)
        if truth is None:
            raise IdentError(f"{campaign_dir}: no truth for {axis}")
        r = identify(est, validation=val, **identify_kw)
        tc = compare_to_truth(r.best, truth, SCORE_BAND_HZ, hold_ts=r.est.hold_ts)
        out[axis] = AxisScore(r.best.name, r.choice["method"], float(r.best.fit_sim),
                              tc.mag_max_db, tc.phase_max_deg, r.choice["reason"])  # fmt: skip
    return out
