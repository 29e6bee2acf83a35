"""The fallback profile: an autopilot hexagcs has no profile for."""

from __future__ import annotations

from hexagcs.autopilots.base import Profile
from hexagcs.link.mav import M


class Generic(Profile):
    """An autopilot hexagcs has no profile for: ArduCopter's mode numbers, no streams
    asked for; campaigns refuse it."""

    key = "generic"

    @property
    def name(self) -> str:  # type: ignore[override]
        ident = self.identity
        if ident is None:
            return "unknown autopilot"
        entry = M.enums["MAV_AUTOPILOT"].get(ident.autopilot)
        return (
            entry.name.removeprefix("MAV_AUTOPILOT_") if entry else f"autopilot {ident.autopilot}"
        )
