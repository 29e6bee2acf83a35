"""hexa-sitl, the simulated hexarotor of this project (``sitl/``): its profile
(:mod:`.profile`), its rate loop as flown (:mod:`.controller`, the one model of it on the
ground) and its log signals and excitation codes (:mod:`.signals`)."""

from hexagcs.autopilots.hexa_sitl.profile import HexaSitl
from hexagcs.autopilots.hexa_sitl.signals import HEXA_SITL_SIGNALS, SID_AXES, SID_SIGNALS

__all__ = ["HEXA_SITL_SIGNALS", "SID_AXES", "SID_SIGNALS", "HexaSitl"]
