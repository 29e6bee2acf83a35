"""The gains PX4's noisy design tries around a placed pole pair, and the stack that flies
them side by side (:meth:`hexagcs.autopilots.px4.plant.NoisyVerification.refine`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class StackedGains:
    """Several PX4 gain sets side by side for :meth:`PX4RateControl.update_many
    <hexagcs.autopilots.px4.controller.PX4RateControl.update_many>`: each of K, P, I, D and
    FF an array over the loops flown at once (the integrator limit and the D-term filter
    shared), so that the refinement's candidates cost about one flight."""

    k: NDArray[np.float64]
    p: NDArray[np.float64]
    i: NDArray[np.float64]
    d: NDArray[np.float64]
    ff: NDArray[np.float64]
    int_lim: float
    dgyro_cutoff_hz: float

    @classmethod
    def of(cls, gains: list, repeat: int = 1) -> StackedGains:
        """``gains`` (:class:`~hexagcs.autopilots.px4.controller.PX4RateGains` sharing the
        integrator limit and the filter), each repeated ``repeat`` times in a row."""
        col = {n: np.repeat([getattr(g, n) for g in gains], repeat) for n in "kpid"}
        ff = np.repeat([g.ff for g in gains], repeat)
        return cls(**col, ff=ff, int_lim=gains[0].int_lim,
                   dgyro_cutoff_hz=gains[0].dgyro_cutoff_hz)  # fmt: skip


#: The gains the noisy design tries around the placed ones (:meth:`~hexagcs.autopilots.px4.plant.NoisyVerification.refine`):
#: KP and KD times these, KI times these, and MC_*RATE_FF. On the grey boxes of the SIH
#: quad's campaigns most of the overshoot the verification read came from the integrator
#: (a roll at λ = −14.4 ± 7.0j: 23 % without the noise, 11-14 % with KI a quarter of it),
#: so the trade is a lower KI for a higher KP at the same speed; FF is tried as well.
REFINE_KP = (1.0, 1.25, 1.5, 1.75, 2.0)
REFINE_KI = (1.0, 0.5, 0.25, 0.1)
REFINE_KD = (0.75, 1.0, 1.35)
REFINE_FF = (0.0, 0.02)
#: Candidates, lowest predicted tracking RMS first, whose verification step is predicted
#: at most (the first within the bound is taken).
REFINE_SCORED = 24
#: Share of the best predicted tracking RMS within which the refinement takes the strongest
#: integrator (the roll above: KI a tenth of the placed one tracked 1 % better than a
#: quarter, with an integrator slower than PX4's default gains').
REFINE_TRACK_SHARE = 0.02
#: Gain margin (dB, as flown) a refined loop keeps at least, besides the design's phase
#: margin (or the placed loop's own, where that is less).
REFINE_GM_DB = 6.0


def refine_candidates(gains) -> list:
    """PX4 gains around ``gains`` (the placed design's): KP, KI and KD scaled by each of
    :data:`REFINE_KP`, :data:`REFINE_KI` and :data:`REFINE_KD`, with each FF of
    :data:`REFINE_FF` and the vehicle's own, in the ideal form; ``gains`` first."""
    from hexagcs.autopilots.px4.controller import from_design

    kp0, ki0, kd0 = gains.k * gains.p, gains.k * gains.i, gains.k * gains.d
    out = [gains]
    for a in REFINE_KP:
        for b in REFINE_KI:
            for c in REFINE_KD:
                for ff in dict.fromkeys((gains.ff, *REFINE_FF)):
                    out.append(from_design(a * kp0, b * ki0, c * kd0, ff=ff,
                                           int_lim=gains.int_lim,
                                           dgyro_cutoff_hz=gains.dgyro_cutoff_hz))  # fmt: skip
    return list(dict.fromkeys(out))
