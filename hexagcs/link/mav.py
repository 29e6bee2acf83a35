"""The MAVLink dialect the ground station speaks, and the constants it uses.

pymavlink picks MAVLink 1 or 2 when its dialect module is first imported, from the
``MAVLINK20`` environment variable; it is set before that import so that the
``ardupilotmega`` dialect packs MAVLink 2 frames whoever imported pymavlink first.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

M = mavlink

#: Our identity on the link: system 255 and component MISSIONPLANNER (190), what
#: ground stations use so that autopilots treat us as one.
GCS_SYSID = 255
GCS_COMPID = M.MAV_COMP_ID_MISSIONPLANNER

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that skips the checks (ArduPilot)
UINT16_MAX = 0xFFFF
UINT32_MAX = 0xFFFFFFFF

#: ArduCopter flight modes, name → custom_mode number, from the dialect's COPTER_MODE.
COPTER_MODES: dict[str, int] = {
    e.name.removeprefix("COPTER_MODE_"): num
    for num, e in M.enums["COPTER_MODE"].items()
    if not e.name.endswith("ENUM_END")
}
COPTER_MODE_NAMES: dict[int, str] = {v: k for k, v in COPTER_MODES.items()}

#: MAV_RESULT number → name without the prefix, e.g. 4 → "FAILED".
RESULT_NAMES: dict[int, str] = {
    num: e.name.removeprefix("MAV_RESULT_")
    for num, e in M.enums["MAV_RESULT"].items()
    if not e.name.endswith("ENUM_END")
}


def command_name(command: int) -> str:
    """``MAV_CMD`` name of a command number without the prefix (the number if unknown)."""
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else str(command)


def text_field(value: object) -> str:
    """A char-array field as text: pymavlink gives str or bytes, possibly NUL-padded."""
    if isinstance(value, bytes | bytearray):
        value = bytes(value).split(b"\0", 1)[0].decode("utf-8", errors="replace")
    return str(value).split("\0", 1)[0]
