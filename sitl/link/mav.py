"""The MAVLink dialect and the constants the link uses.

pymavlink picks the wire protocol when its dialect module is first imported; the
environment variable is set before that import so the ``ardupilotmega`` dialect speaks
MAVLink 2 whatever imported pymavlink first (``mavutil`` reads the same variable).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

SYSID = 1
COMPID = 1  # MAV_COMP_ID_AUTOPILOT1

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that skips checks, as ArduPilot
UINT16_MAX = 0xFFFF
UINT32_MAX = 0xFFFFFFFF

#: Lowest STATUSTEXT severity numbers are the most severe (MAV_SEVERITY).
SEV_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
SEV_ERROR = mavlink.MAV_SEVERITY_ERROR
SEV_WARNING = mavlink.MAV_SEVERITY_WARNING
SEV_NOTICE = mavlink.MAV_SEVERITY_NOTICE
SEV_INFO = mavlink.MAV_SEVERITY_INFO


def new_tx() -> mavlink.MAVLink:
    """A MAVLink object that packs messages as the autopilot (sysid 1, compid 1)."""
    mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    return mav


def new_rx() -> mavlink.MAVLink:
    """A parser that turns garbage into ``BAD_DATA`` messages instead of raising."""
    mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
    mav.robust_parsing = True
    return mav


def targets_us(target_system: int, target_component: int | None = None) -> bool:
    """True when a message addressed to (system, component) is for this autopilot.

    0 is the broadcast address for both, as in ArduPilot's routing.
    """
    if target_system not in (0, SYSID):
        return False
    return target_component is None or target_component in (0, COMPID)


def text_field(value: object) -> str:
    """A char-array field as text (pymavlink gives str or bytes; NULs and junk dropped)."""
    if isinstance(value, bytes | bytearray):
        value = bytes(value).split(b"\0", 1)[0].decode("ascii", errors="replace")
    return str(value).split("\0", 1)[0]
