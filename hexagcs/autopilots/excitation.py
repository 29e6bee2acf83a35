"""What a campaign asks an autopilot's profile to fit its excitation to the vehicle.

A mixin of :class:`hexagcs.autopilots.base.Profile`: the thrust left above a hover from its
reported throttle, and the parameters that hold the position during the System ID mode
against the wind (:mod:`hexagcs.campaigns.amplitude`, :mod:`hexagcs.campaigns.fitting`).
"""

from __future__ import annotations

from collections.abc import Mapping


class ExcitationFit:
    """The defaults: the throttle is the rotors' own, and nothing holds the position in the
    System ID mode."""

    def thrust_headroom(self, throttle: float) -> float:
        """Share of the rotor range left above a hover at ``throttle`` (its reported
        throttle, 0…1): what an excitation may turn the vehicle with."""
        return 1.0 - throttle

    def excitation_hold(
        self, params: Mapping[str, float], lean_rad: float, max_drift_m: float
    ) -> dict[str, float]:
        """Parameters that hold the vehicle's position during its System ID mode against a
        wind that takes ``lean_rad`` of lean in the hover, within the mission's drift limit
        (empty where the autopilot holds nothing there, or holds it well enough)."""
        return {}

    def excitation_hold_stronger(self, params: Mapping[str, float]) -> dict[str, float]:
        """Parameters that hold the position harder during the System ID mode than
        ``params`` do, set in flight when an excitation carries the vehicle towards the
        mission's drift limit (empty where there is nothing to raise)."""
        return {}
