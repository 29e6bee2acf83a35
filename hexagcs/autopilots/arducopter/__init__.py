"""ArduCopter, on a real vehicle or in ArduPilot's SITL: its profile (:mod:`.profile`), its
rate loop AC_PID (:mod:`.controller`), its log signals and excitation codes
(:mod:`.signals`), and its gyro filters (:mod:`.filters`) with where its log keeps the gyro
(:mod:`.gyrolog`)."""

from hexagcs.autopilots.arducopter.profile import (
    ArduCopter,
    pilot_throttle,
    stick_input_for,
)
from hexagcs.autopilots.arducopter.signals import ARDUCOPTER_SIGNALS, SID_AXES

__all__ = ["ARDUCOPTER_SIGNALS", "SID_AXES", "ArduCopter", "pilot_throttle", "stick_input_for"]
