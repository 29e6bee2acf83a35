"""Gyro filters and rate gains designed together, from one flight's gyro and its models.

The identified plant of each axis goes from the rate controller's output to the rate the
controller measures: the gyro after the vehicle's current filters. Other gyro filters make
another plant, G·F_new/F_old, whose extra phase lag at the crossover is phase margin lost.
:func:`design` therefore

1. takes the harmonic notch of :func:`hexagcs.filters.analysis.recommend` (every chosen
   harmonic :data:`~hexagcs.filters.analysis.HARMONIC_TARGET_DB` down at every throttle
   flown, with the least lag at the crossover) and candidate gyro low-passes that take
   every peak no notch covers :data:`~hexagcs.filters.analysis.RESONANCE_TARGET_DB` down;
2. screens each candidate (a gyro low-pass for all axes, a D-term low-pass per axis where
   the autopilot has one) with the gains designed on the current filters: the exact phase
   margin as flown with the filter change in the loop
   (:func:`~hexagcs.filters.joint.filter_change.margins_with`), and the D-term noise the
   pre-filter gyro would give (:func:`hexagcs.filters.dterm.noise.dterm_noise`;
   :mod:`~hexagcs.filters.joint.screening`);
3. trades the D term's noise with the gains designed again
   (:mod:`~hexagcs.filters.joint.lowpass_trade`, :mod:`hexagcs.filters.dterm.trade`), else
   keeps the screening's choice (within
   :data:`~hexagcs.filters.joint.screening.PM_BUDGET_DEG` and
   :data:`~hexagcs.filters.joint.screening.NOISE_SLACK`), and designs the gains again on
   the plant with the chosen filters' lag (:func:`~hexagcs.filters.joint.redesign.redesign`:
   the change of lag at the crossover as a change of the plant's delay, so that the pole
   placement, the margins and the flown step all see it), reporting the exact margins of
   the result with the filters in the loop.

The modules, one concern each: :mod:`~hexagcs.filters.joint.study` (what the design takes
in), :mod:`~hexagcs.filters.joint.filter_change` (other filters in the loop),
:mod:`~hexagcs.filters.joint.peaks`, :mod:`~hexagcs.filters.joint.screening`,
:mod:`~hexagcs.filters.joint.lowpass_trade`, :mod:`~hexagcs.filters.joint.redesign`,
:mod:`~hexagcs.filters.joint.summary` (the changes and the report's lines) and
:mod:`~hexagcs.filters.joint.filters_and_gains` (:func:`design`).

Everything here is pure: gyro batches, models and parameters in; filters, gains, margins
and each peak's attenuation out (:class:`JointDesign`). See docs/filters.md.
"""

from hexagcs.filters.joint.filters_and_gains import JointDesign, design
from hexagcs.filters.joint.study import AxisInput, NoiseStudy

__all__ = ["AxisInput", "JointDesign", "NoiseStudy", "design"]
