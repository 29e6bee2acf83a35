"""Autopilot profiles: one per autopilot, picked from what the vehicle says about itself.

:func:`identify` asks the vehicle for AUTOPILOT_VERSION and for the marker parameters of
every profile at once, and returns the profile that matches (:class:`Generic` when none
does). :func:`attach` then asks the vehicle for the telemetry its profile needs and sets
the mode table and the RC channel map. ``hexagcs.vehicle.connect`` does both.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from typing import Any

from hexagcs.autopilots.arducopter import ArduCopter
from hexagcs.autopilots.base import (
    Identity,
    Profile,
    RateGainNames,
    ReadyState,
    custom_version_text,
    version_text,
)
from hexagcs.autopilots.generic import Generic
from hexagcs.autopilots.hexa_sitl import HexaSitl
from hexagcs.autopilots.px4 import PX4
from hexagcs.autopilots.px4.log import Px4Log
from hexagcs.errors import HexaError, UnsupportedError
from hexagcs.link.mav import M, text_field

#: Tried in this order; the first that matches wins.
PROFILES: tuple[type[Profile], ...] = (HexaSitl, ArduCopter, PX4)
#: The profiles whose flight logs hexagcs reads, by the kind of log (``FlightLog.kind``).
LOG_PROFILES: tuple[type[Profile], ...] = (ArduCopter, PX4)
#: Wall seconds to wait for the vehicle to answer (markers are re-asked every RESEND_S).
IDENTIFY_TIMEOUT_S = 3.0
RESEND_S = 0.5
#: After a marker answered: how much longer AUTOPILOT_VERSION may take.
VERSION_GRACE_S = 0.5

__all__ = [
    "LOG_PROFILES",
    "PROFILES",
    "Px4Log",
    "ArduCopter",
    "PX4",
    "Generic",
    "HexaSitl",
    "Identity",
    "Profile",
    "RateGainNames",
    "ReadyState",
    "attach",
    "identify",
    "local_vehicle",
    "log_profile",
    "manifest_profile",
    "profile_by_key",
    "profile_for",
]


def local_vehicle() -> Profile:
    """The profile of the vehicle hexagcs starts itself when no ``--connect`` is given
    (:class:`hexagcs.localsitl.LocalSitl`): what a mission, an excitation or a stick curve
    is for when no vehicle is named."""
    return HexaSitl()


#: The profile of a campaign directory whose manifest names none: those are from before
#: profiles were recorded, and all of them flew hexa-sitl.
UNRECORDED_PROFILE = HexaSitl.key


def profile_by_key(key: str | None) -> Profile:
    """The profile whose ``key`` is ``key``: :data:`UNRECORDED_PROFILE`'s for None (a
    manifest without one), :class:`Generic` for a key hexagcs has no profile for."""
    if key is None:
        key = UNRECORDED_PROFILE
    for cls in PROFILES:
        if cls.key == key:
            return cls()
    return Generic()


def manifest_profile(manifest: dict) -> Profile:
    """The profile a campaign's manifest recorded (:func:`profile_by_key`)."""
    entry = manifest.get("autopilot") if isinstance(manifest, dict) else None
    key = entry.get("profile") if isinstance(entry, dict) else None
    return profile_by_key(key if isinstance(key, str) else None)


def log_profile(kind: str) -> Profile:
    """The profile of the autopilot that writes logs of ``kind`` ("dataflash", "ulog").

    Raises
    ------
    UnsupportedError
        For a kind of log no profile writes.
    """
    for cls in LOG_PROFILES:
        if cls.log_kind == kind:
            return cls()
    raise UnsupportedError(f"hexagcs reads no {kind} logs")


def profile_for(identity: Identity) -> Profile:
    """The profile of the first autopilot in :data:`PROFILES` that ``identity`` matches."""
    for cls in PROFILES:
        if cls.matches(identity):
            return cls(identity)
    return Generic(identity)


async def identify(vehicle: Any, timeout: float = IDENTIFY_TIMEOUT_S) -> Profile:
    """Ask the vehicle who it is and return its profile (see the module docstring)."""
    tm = vehicle.telemetry
    conn = vehicle.conn
    markers = tuple(dict.fromkeys(n for cls in PROFILES for n in cls.marker_params))
    found: set[str] = set()
    version: list[Any] = []
    got_marker = asyncio.Event()
    got_version = asyncio.Event()

    def on_message(m: Any) -> None:
        if m.get_srcSystem() != tm.target_system:
            return
        if m.get_type() == "AUTOPILOT_VERSION":
            version.append(m)
            got_version.set()
        elif text_field(m.param_id) in markers:
            found.add(text_field(m.param_id))
            got_marker.set()

    sub = conn.subscribe(on_message, ("AUTOPILOT_VERSION", "PARAM_VALUE"))
    try:
        end = time.monotonic() + timeout
        while not got_marker.is_set() and time.monotonic() < end:
            if not got_version.is_set():
                conn.send(
                    M.MAVLink_command_long_message(
                        tm.target_system,
                        tm.target_component,
                        M.MAV_CMD_REQUEST_MESSAGE,
                        0,
                        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                        0,
                        0,
                        0,
                        0,
                        0,
                        0,
                    )
                )
            for name in markers:
                conn.send(
                    M.MAVLink_param_request_read_message(
                        tm.target_system, tm.target_component, name.encode(), -1
                    )
                )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(got_marker.wait(), min(RESEND_S, end - time.monotonic()))
        if not got_version.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(got_version.wait(), VERSION_GRACE_S)
        # The other markers of the same reply burst, if any, are in by now.
        await asyncio.sleep(0)
    finally:
        sub.cancel()
    av = version[0] if version else None
    identity = Identity(
        autopilot=tm.autopilot,
        mav_type=tm.mav_type,
        version=version_text(int(av.flight_sw_version)) if av is not None else "",
        custom_version=custom_version_text(av.flight_custom_version) if av is not None else "",
        markers=frozenset(found),
    )
    return profile_for(identity)


async def attach(vehicle: Any, profile: Profile) -> None:
    """Make the vehicle API speak ``profile``: mode table, telemetry, RC channel map."""
    vehicle.profile = profile
    vehicle.telemetry.modes = dict(profile.modes)
    vehicle.action.mode_command = profile.mode_command
    vehicle.param.set_encoding(profile.param_encoding, profile.params_over_ftp)
    vehicle.manual.protocol = profile.manual_protocol
    vehicle.logs.auto_method = profile.log_method
    vehicle.logs.queues_requests = profile.log_requests_queued
    vehicle.logs.ftp_layout = profile.log_ftp_layout
    vehicle.logs.request_chunk = profile.log_request_chunk
    try:
        await profile.request_streams(vehicle)
    except HexaError:
        pass  # telemetry stays as the vehicle sends it; the caller sees what is missing
    rcmap: dict[str, float] = {}
    for name in profile.rc_map_params:
        with contextlib.suppress(HexaError):
            rcmap[name] = await vehicle.param.get(name)
    vehicle.manual.sticks.channel_map = profile.channel_map(rcmap)
