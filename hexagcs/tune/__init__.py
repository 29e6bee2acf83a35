"""Tuning of the rate PIDs by dominant pole placement (thesis chapter 6).

Pure computation: :mod:`~hexagcs.tune.dominant_poles` (gains (6.5), equivalent loop (6.7),
KP by the −mα rule), :mod:`~hexagcs.tune.analysis` (closed loop, step metrics),
:mod:`~hexagcs.tune.margins` (stability margins as designed and as flown),
:mod:`~hexagcs.tune.checks` (the loop as flown), :mod:`~hexagcs.tune.gains` (onboard
parameters and the gains file) and :mod:`~hexagcs.tune.plots` (figures, imported on demand).
"""

from hexagcs.tune.analysis import StepMetrics, step_metrics
from hexagcs.tune.checks import CheckReport, OnboardLoop, Thresholds, check, enforce
from hexagcs.tune.dominant_poles import (
    DominantPoleDesign,
    InfeasibleDesign,
    design,
    equivalent_loop,
    ki_kd,
    smallest_kp,
)
from hexagcs.tune.gains import OnboardGains, onboard_gains, write_gains_file
from hexagcs.tune.margins import Margins, design_margins
from hexagcs.tune.plant import Plant, load_model

__all__ = [
    "CheckReport",
    "DominantPoleDesign",
    "InfeasibleDesign",
    "Margins",
    "OnboardGains",
    "OnboardLoop",
    "Plant",
    "StepMetrics",
    "Thresholds",
    "check",
    "design",
    "design_margins",
    "enforce",
    "equivalent_loop",
    "ki_kd",
    "load_model",
    "onboard_gains",
    "smallest_kp",
    "step_metrics",
    "write_gains_file",
]
