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
#: Largest magnitude (dB) and phase (°) errors per axis, and the least validation fit (%):
#: the goals of the mission hexagcs recommends.
GOALS = {"roll": (1.0, 5.0), "pitch": (1.0, 5.0), "yaw": (2.0, 10.0)}
MIN_FIT_GOAL = 90.0
#: Per mission (by name): its goals and least fit (None: no fit goal). The thesis's
#: campaign (Table 5.1) saturates the loop a fifth of the time and sweeps yaw only to
#: 2 Hz: 2 dB / 10° on every axis.
MISSION_GOALS = {
    "linear_sim": (GOALS, MIN_FIT_GOAL),
    "thesis_sim": ({"roll": (2.0, 10.0), "pitch": (2.0, 10.0), "yaw": (2.0, 10.0)}, None),
}


def mission_goals(name: str) -> tuple[dict[str, tuple[float, float]], float | None]:
    """A mission's goals and least validation fit (:data:`GOALS` for one not listed)."""
    return MISSION_GOALS.get(name, (GOALS, MIN_FIT_GOAL))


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

    def meets(
        self, axis: str, goals: dict | None = None, min_fit: float | None = MIN_FIT_GOAL
    ) -> bool:
        """Within ``goals`` (default :data:`GOALS`) and ``min_fit`` (None: no fit goal)."""
        mag, ph = (goals or GOALS)[axis]
        fit_ok = min_fit is None or self.fit >= min_fit
        return self.mag_db <= mag and self.phase_deg <= ph and fit_ok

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
