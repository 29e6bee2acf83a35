"""Tuning of the rate PIDs by dominant pole placement (thesis chapter 6).

Pure computation: :mod:`~hexagcs.tune.dominant_poles` (gains (6.5), equivalent loop (6.7),
KP by the −mα rule), :mod:`~hexagcs.tune.analysis` (closed loop, step metrics),
:mod:`~hexagcs.tune.margins` (stability margins as designed and as flown),
:mod:`~hexagcs.tune.checks` (the loop as flown), :mod:`~hexagcs.tune.gains` (onboard
parameters and the gains file) and :mod:`~hexagcs.tune.plots` (figures, imported on demand).

The package imports none of them itself: each autopilot's controller model
(:mod:`hexagcs.autopilots`) builds on :mod:`~hexagcs.tune.controllers.base` and
:mod:`~hexagcs.tune.plant`, and the checks on those models.
"""
