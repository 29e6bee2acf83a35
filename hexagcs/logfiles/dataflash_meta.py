"""What a DataFlash log says about its flight besides its data: parameters, modes, texts,
armed and landed intervals, and which firmware on which board wrote it.

Read from the small messages every ArduPilot vehicle logs (PARM, MODE, MSG, VER, ARM, EV)
once :mod:`hexagcs.logfiles.dataflash` has decoded them.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

import numpy as np

from hexagcs.logfiles.flightlog import ModeChange, Provenance, intervals_from_events

if TYPE_CHECKING:
    from hexagcs.logfiles.dataflash import DataFlashLog

#: ArduPilot's LogEvent ids used for the armed and landed state.
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28

#: ArduPilot HAL board types (VER.BT) that name the board on their own.
BOARD_TYPES = {3: "SITL", 7: "Linux", 10: "ChibiOS", 12: "ESP32"}


def record_times(cols: dict[str, np.ndarray]) -> np.ndarray:
    """A message's record times (s) from its TimeUS or TimeMS column (NaN without)."""
    if "TimeUS" in cols:
        return cols["TimeUS"].astype(np.float64) * 1e-6
    if "TimeMS" in cols:
        return cols["TimeMS"].astype(np.float64) * 1e-3
    n = len(next(iter(cols.values()))) if cols else 0
    return np.full(n, np.nan)


_VERSION = re.compile(r"^(Ardu\w+|Rover|Blimp|AntennaTracker|APM:\w+)\s+V?(\d+\.\d+(?:\.\d+)?\S*)")
_BOARD = re.compile(r"^(\S+) [0-9A-F]{8} [0-9A-F]{8} [0-9A-F]{8}$")


def fill_metadata(log: DataFlashLog) -> None:
    """Parameters, modes, texts, armed/landed intervals and provenance from the small messages."""
    m = log.messages
    if "PARM" in m:
        t = record_times(m["PARM"])
        seen: dict[str, list[tuple[float, float]]] = {}
        for tc, name, value in zip(t.tolist(), m["PARM"]["Name"].tolist(),
                                   m["PARM"]["Value"].tolist(), strict=True):  # fmt: skip
            seen.setdefault(name, []).append((tc, value))
            log.params[name] = value
        log.param_history = {k: v for k, v in seen.items() if len(v) > 1}
    if "MSG" in m:
        log.texts = list(
            zip(record_times(m["MSG"]).tolist(), m["MSG"]["Message"].tolist(), strict=True)
        )
    log.provenance = provenance(log)
    if "MODE" in m:
        log.modes = mode_changes(m["MODE"], log.provenance.vehicle)
    log.armed = armed_intervals(log)
    if "EV" in m:
        ev = m["EV"]["Id"]
        sel = np.isin(ev, (EV_LAND_COMPLETE, EV_NOT_LANDED))
        log.airborne = intervals_from_events(record_times(m["EV"])[sel], ev[sel] == EV_NOT_LANDED,
                                             log.t_start, log.t_end)  # fmt: skip


def armed_intervals(log: DataFlashLog) -> list[tuple[float, float]]:
    m = log.messages
    if "ARM" in m:
        return intervals_from_events(record_times(m["ARM"]), m["ARM"]["ArmState"] > 0,
                                     log.t_start, log.t_end)  # fmt: skip
    if "EV" in m:
        ev = m["EV"]["Id"]
        sel = np.isin(ev, (EV_ARMED, EV_DISARMED))
        return intervals_from_events(record_times(m["EV"])[sel], ev[sel] == EV_ARMED,
                                     log.t_start, log.t_end)  # fmt: skip
    return []


def provenance(log: DataFlashLog) -> Provenance:
    vehicle = version = frame = board = ""
    ver = log.messages.get("VER")
    texts = [s for _, s in log.texts]
    if ver is not None and "FWS" in ver and len(ver["FWS"]):
        texts.insert(0, ver["FWS"][0])
    for s in texts:
        hit = _VERSION.match(s)
        if hit and not vehicle:
            vehicle, version = hit.group(1), hit.group(2)
        if s.startswith("Frame: ") and not frame:
            frame = s[len("Frame: ") :].strip()
        hit = _BOARD.match(s)
        if hit and not board:
            board = hit.group(1)
    if ver is not None and not board and "BT" in ver and len(ver["BT"]):
        board = BOARD_TYPES.get(int(ver["BT"][0]), "")
    if not frame and "FRAME_CLASS" in log.params:
        frame = f"FRAME_CLASS {log.params['FRAME_CLASS']:g}, FRAME_TYPE {log.params.get('FRAME_TYPE', 0):g}"
    return Provenance("ArduPilot", vehicle, version, frame, board)


def mode_names(vehicle: str) -> dict[int, str]:
    from pymavlink import mavutil

    table = {"ArduCopter": mavutil.mode_mapping_acm, "ArduPlane": mavutil.mode_mapping_apm,
             "Rover": mavutil.mode_mapping_rover, "ArduRover": mavutil.mode_mapping_rover,
             "ArduSub": mavutil.mode_mapping_sub, "AntennaTracker": mavutil.mode_mapping_tracker}  # fmt: skip
    return dict(table.get(vehicle, mavutil.mode_mapping_acm))


def mode_changes(cols: dict[str, np.ndarray], vehicle: str) -> list[ModeChange]:
    names = mode_names(vehicle)
    t = record_times(cols)
    if "ModeNum" in cols:
        nums = cols["ModeNum"].astype(int)
    else:
        nums = np.asarray([v if isinstance(v, int | np.integer) else -1 for v in cols["Mode"]])
    reasons = cols.get("Rsn")
    out = []
    for i, (tc, num) in enumerate(zip(t.tolist(), nums.tolist(), strict=True)):
        mode = cols["Mode"][i] if "Mode" in cols else num
        name = mode.upper() if isinstance(mode, str) else names.get(int(num), f"MODE{num}")
        out.append(ModeChange(tc, int(num), name, int(reasons[i]) if reasons is not None else None))
    return out
