"""A virtual RC transmitter driven by key presses.

Terminals report key presses (and auto-repeats) but never key releases, so a stick held
by a key cannot be told apart from a stick let go: :class:`Transmitter` treats each press
as a nudge of the stick and lets roll, pitch and yaw spring back to centre once the
presses stop, the way a self-centring gimbal does. Throttle has no spring, like the
ratchet on a real transmitter's throttle gimbal, so the vehicle keeps its power while the
pilot's hands are elsewhere.

Stick conventions follow the vehicle (:func:`sitl.vehicle.sticks_from_channels`): roll,
pitch and yaw in −1…1 (roll right, nose up, yaw right positive) and throttle in 0…1.
Pushing the pitch stick forward lowers the nose, so it makes pitch negative.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

#: Deflection added by one press (or auto-repeat) of a roll, pitch or yaw key.
STEP = 0.25
#: Largest deflection the keys can reach; full stick is rarely what a keyboard pilot means.
MAX_DEFLECTION = 0.8
#: After the last press the stick holds this long, so the pause between a key's first
#: press and its first auto-repeat (typically 0.25–0.5 s) does not flick the stick back.
HOLD_S = 0.12
#: Time for a full deflection to return to centre once it starts springing back.
RETURN_S = 0.3
#: Throttle change per press of the throttle keys.
THROTTLE_STEP = 0.05
#: Throttle stick centre: in ALT_HOLD and LOITER it holds altitude (the stick there is a
#: climb rate), and it keeps the motors spinning in LAND until the vehicle disarms.
MID_THROTTLE = 0.5

AXES = ("roll", "pitch", "yaw")


@dataclass
class _Spring:
    value: float = 0.0
    at_release: float = 0.0  # value when the last press was made
    last_press: float = -1e9  # clock time of the last press

    def press(self, direction: float, now: float) -> None:
        v = self.value
        if v * direction < 0:
            v = 0.0  # reversing: start from centre, not from the far side
        self.value = max(-MAX_DEFLECTION, min(MAX_DEFLECTION, v + direction * STEP))
        self.at_release = self.value
        self.last_press = now

    def update(self, now: float) -> float:
        since = now - self.last_press - HOLD_S
        if since <= 0:
            return self.value
        # Linear return from the value at release, taking RETURN_S for full deflection.
        left = abs(self.at_release) - since / RETURN_S * MAX_DEFLECTION
        self.value = 0.0 if left <= 0 else (left if self.at_release > 0 else -left)
        return self.value

    def centre(self) -> None:
        self.value = self.at_release = 0.0
        self.last_press = -1e9


class Transmitter:
    """Stick positions set by key presses, with spring-back on roll, pitch and yaw.

    Parameters
    ----------
    clock : callable, optional
        Time source in seconds (``time.monotonic``); tests pass a fake one.

    Notes
    -----
    Call :meth:`update` regularly (the flight screen does so at 50 Hz) to advance the
    spring-back; :meth:`sticks` returns the current positions without advancing it.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._springs = {a: _Spring() for a in AXES}
        self.throttle = 0.0

    # -- keys --------------------------------------------------------------------------

    def nudge(self, axis: str, direction: float) -> None:
        """One press towards ``direction`` (+1 or −1) on ``axis`` (roll, pitch, yaw)."""
        self._springs[axis].press(direction, self._clock())

    def throttle_step(self, direction: float) -> None:
        """Raise (+1) or lower (−1) the throttle by one step; it stays there."""
        self.throttle = max(0.0, min(1.0, round(self.throttle + direction * THROTTLE_STEP, 4)))

    def set_throttle(self, value: float) -> None:
        """Put the throttle at ``value`` (0…1)."""
        self.throttle = max(0.0, min(1.0, float(value)))

    def centre(self, throttle: float | None = None) -> None:
        """Centre roll, pitch and yaw at once; optionally move the throttle too."""
        for s in self._springs.values():
            s.centre()
        if throttle is not None:
            self.set_throttle(throttle)

    # -- state -------------------------------------------------------------------------

    def update(self) -> tuple[float, float, float, float]:
        """Advance the spring-back to now; returns ``(roll, pitch, yaw, throttle)``."""
        now = self._clock()
        for s in self._springs.values():
            s.update(now)
        return self.sticks()

    def sticks(self) -> tuple[float, float, float, float]:
        """``(roll, pitch, yaw, throttle)`` as last updated."""
        s = self._springs
        return s["roll"].value, s["pitch"].value, s["yaw"].value, self.throttle

    @property
    def centred(self) -> bool:
        """True when roll, pitch and yaw are all at centre."""
        return all(s.value == 0.0 for s in self._springs.values())
