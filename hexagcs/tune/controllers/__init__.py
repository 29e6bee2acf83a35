"""The contract of a discrete rate-controller model and what design and checks do with one.

:class:`~hexagcs.tune.controllers.base.RateController` is what design and checks use:
step it (:func:`~hexagcs.tune.controllers.base.simulate_step`), read its discrete
frequency response (margins of the loop as flown), map it to the autopilot's parameters.
Each autopilot's model lives with its profile under :mod:`hexagcs.autopilots` and is
looked up by :func:`hexagcs.autopilots.loops.loop_model`.
"""

from __future__ import annotations

from hexagcs.tune.controllers.base import (
    RateController,
    flown_loop_response,
    replay,
    simulate_step,
)

__all__ = ["RateController", "flown_loop_response", "replay", "simulate_step"]
