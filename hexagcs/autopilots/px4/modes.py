"""PX4's flight modes as HEARTBEAT's ``custom_mode`` carries them.

PX4 packs ``custom_mode`` as a union of a reserved 16-bit field, the main mode (bits
16–23) and the sub-mode (bits 24–31, used by AUTO: Takeoff, Hold ("LOITER"), Mission,
Return, Land, …). MAV_CMD_DO_SET_MODE takes them apart: param1 the base-mode flag
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the main mode, param3 the sub-mode.
"""

from __future__ import annotations

#: Main modes (px4_custom_mode.h, PX4_CUSTOM_MAIN_MODE_*).
MAIN_MODES = {
    "MANUAL": 1,
    "ALTCTL": 2,
    "POSCTL": 3,
    "AUTO": 4,
    "ACRO": 5,
    "OFFBOARD": 6,
    "STABILIZED": 7,
}
#: AUTO's sub-modes (PX4_CUSTOM_SUB_MODE_AUTO_*).
AUTO_SUB_MODES = {
    "READY": 1,
    "TAKEOFF": 2,
    "LOITER": 3,
    "MISSION": 4,
    "RTL": 5,
    "LAND": 6,
    "FOLLOW_TARGET": 8,
    "PRECLAND": 9,
}
#: Main modes whose throttle stick is the thrust (no altitude hold): PX4 arms in them
#: only with the throttle low.
MANUAL_THROTTLE_MODES = ("MANUAL", "STABILIZED", "ACRO")


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT ``custom_mode`` of main mode ``main`` and sub-mode ``sub``."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def split(number: int) -> tuple[int, int]:
    """(main mode, sub-mode) of a ``custom_mode``."""
    return (number >> 16) & 0xFF, (number >> 24) & 0xFF


def mode_table() -> dict[str, int]:
    """Mode name → ``custom_mode``: the main modes, AUTO's as ``AUTO.<SUB>``."""
    table = {name: custom_mode(n) for name, n in MAIN_MODES.items() if name != "AUTO"}
    for sub, n in AUTO_SUB_MODES.items():
        table[f"AUTO.{sub}"] = custom_mode(MAIN_MODES["AUTO"], n)
    return table


MODES: dict[str, int] = mode_table()


def set_mode_params(number: int) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE param1–3 for ``custom_mode`` ``number``."""
    main, sub = split(number)
    return (1.0, float(main), float(sub))  # 1: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
