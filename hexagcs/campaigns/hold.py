"""One ground station at a time: holding a vehicle, and noticing another one driving it.

A campaign or an autotune holds the vehicle from its first command to its last: its link
and its ground-station heartbeat stay up, also while it identifies on the ground
(:func:`holding`). Autopilots pass a ground station's heartbeat on to their other links
(ArduPilot routes it as a broadcast message; hexa-sitl to its other peers), so another
hexagcs hears it and refuses to arm or fly (:class:`ForeignWatch`).

Before arming and before every manoeuvre the runner also asks :class:`ForeignWatch` for
signs of another ground station driving the vehicle: a ground-station heartbeat, RC
overrides it did not send (the stick channels of RC_CHANNELS at a value it never sent
while it overrides them), a mode it did not command. Before uploading gains or flying a
verification, a tuner checks the vehicle is as its campaign left it
(:func:`changed_since`): no flight since (no newer log), the rate gains as recorded.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import deque
from collections.abc import AsyncIterator, Iterable, Mapping
from typing import Any

from hexagcs.errors import VehicleBusyError
from hexagcs.link.mav import M
from hexagcs.vehicle import PROCESS_MARK, connect

#: Wall seconds within which a heartbeat of another ground station counts as its presence
#: (heartbeats come once a second).
GCS_HEARD_S = 3.0
#: Wall seconds to listen after connecting before saying nobody else is there.
LISTEN_S = 1.5
#: Wall seconds of our own overrides remembered, to recognise them in RC_CHANNELS.
SENT_WINDOW_S = 5.0
#: Wall seconds an override must have been ours before RC_CHANNELS is held to it (the
#: report before it took effect showed the radio's value).
OVERRIDE_SETTLE_S = 0.5
#: PWM µs within which a reported value is one we sent.
PWM_TOLERANCE = 2
#: Reports of a stick channel at a value we never sent (since our override began) before
#: it is another's override.
FOREIGN_REPORTS = 3
#: Reported values that are a stick's (anything else, 0 or 65535 included, says no input).
PWM_VALID = (800, 2200)


def busy(detail: str) -> VehicleBusyError:
    """The one-line refusal (exit 8) when another ground station drives the vehicle."""
    return VehicleBusyError(
        f"another ground station drives the vehicle ({detail}): hexagcs leaves it alone; "
        "stop the other one (or wait for its campaign to end) and run again"
    )


class ForeignWatch:
    """Follows one vehicle connection for signs of another ground station.

    Parameters
    ----------
    vehicle : hexagcs.vehicle.Vehicle
        The connection to watch; its RC streamer's sends are remembered.
    """

    def __init__(self, vehicle: Any) -> None:
        self.vehicle = vehicle
        self.started = time.monotonic()
        self.gcs_heard: dict[tuple[int, int], float] = {}
        self._sent: deque[tuple[float, tuple[int, ...]]] = deque()
        self._since: dict[int, float] = {}  # channel index → wall time our streak began
        self._foreign: dict[int, int] = {}  # channel index → reports at a foreign value
        self._last: list[int] = []  # the last RC_CHANNELS values
        self._before: dict[int, int] = {}  # channel index → its value before our streak
        self.foreign_rc: tuple[int, int] | None = None  # (channel, µs) last seen
        self._sub = vehicle.conn.subscribe(self._on_message, ("HEARTBEAT", "RC_CHANNELS"))
        vehicle.manual.on_sent = self._on_sent

    def close(self) -> None:
        self._sub.cancel()
        if getattr(self.vehicle.manual, "on_sent", None) == self._on_sent:
            self.vehicle.manual.on_sent = None

    # -- what comes in ---------------------------------------------------------------

    def _on_message(self, m: Any) -> None:
        if m.get_type() == "HEARTBEAT":
            if m.type == M.MAV_TYPE_GCS and m.custom_mode != PROCESS_MARK:
                self.gcs_heard[(m.get_srcSystem(), m.get_srcComponent())] = time.monotonic()
            return
        if m.get_srcSystem() != self.vehicle.telemetry.target_system:
            return
        self._check_rc([getattr(m, f"chan{i}_raw") for i in range(1, 19)])

    def _on_sent(self, channels: Iterable[int]) -> None:
        now = time.monotonic()
        chans = tuple(channels)
        self._sent.append((now, chans))
        while self._sent and now - self._sent[0][0] > SENT_WINDOW_S:
            self._sent.popleft()
        for i, v in enumerate(chans):
            if 0 < v < 65535:
                if i not in self._since:
                    self._since[i] = now
                    # A report from before the override reached the vehicle shows this.
                    self._before[i] = self._last[i] if i < len(self._last) else 0
            elif v == 0:
                self._since.pop(i, None)  # released to the radio
                self._foreign.pop(i, None)

    def _check_rc(self, reported: list[int]) -> None:
        now = time.monotonic()
        self._last = reported
        for i, since in self._since.items():
            if i >= len(reported) or now - since < OVERRIDE_SETTLE_S:
                continue
            ours = [c[i] for _, c in self._sent if i < len(c) and 0 < c[i] < 65535]
            if not ours:
                continue
            value = reported[i]
            if not PWM_VALID[0] <= value <= PWM_VALID[1] or value == self._before.get(i):
                continue
            if any(abs(value - x) <= PWM_TOLERANCE for x in ours):
                continue  # ours (another's stream interleaves with it: not reset)
            self._foreign[i] = self._foreign.get(i, 0) + 1
            if self._foreign[i] >= FOREIGN_REPORTS:
                self.foreign_rc = (i + 1, value)

    # -- what the runner asks ----------------------------------------------------------

    async def listened(self, seconds: float = LISTEN_S) -> None:
        """Wait until the link has been heard for ``seconds`` of wall time."""
        left = self.started + seconds - time.monotonic()
        if left > 0:
            await asyncio.sleep(left)

    def other_gcs(self) -> str | None:
        now = time.monotonic()
        heard = [k for k, t in self.gcs_heard.items() if now - t <= GCS_HEARD_S]
        if not heard:
            return None
        sysid, compid = heard[0]
        return f"heartbeats of a ground station, system {sysid} component {compid}"

    def problem(self, expected_mode: str | None = None) -> str | None:
        """What says another ground station drives the vehicle now, or None.

        ``expected_mode`` is the mode this ground station last commanded (None: not
        checked).
        """
        gcs = self.other_gcs()
        if gcs:
            return gcs
        if self.foreign_rc is not None:
            ch, value = self.foreign_rc
            return f"RC channel {ch} at {value} µs, an override hexagcs did not send"
        t = self.vehicle.telemetry
        if expected_mode is not None and t.mode_name and t.mode_name != expected_mode:
            return f"mode {t.mode_name}, commanded {expected_mode}"
        return None

    def check(self, expected_mode: str | None = None) -> None:
        """Raise the one-line refusal (:func:`busy`) when :meth:`problem` finds something."""
        why = self.problem(expected_mode)
        if why:
            raise busy(why)


@contextlib.asynccontextmanager
async def holding(address: str) -> AsyncIterator[Any]:
    """Keep a link and its ground-station heartbeat to the vehicle at ``address`` while
    the body runs (a tuner identifying on the ground), so that others hear it."""
    v = await connect(address, timeout=15.0)
    try:
        yield v
    finally:
        await v.close()


async def changed_since(
    vehicle: Any, manifest: Mapping[str, Any], expected: Mapping[str, float]
) -> str | None:
    """How the vehicle is no longer as a campaign (``manifest``) left it, or None.

    A log newer than the campaign's last flight's says it flew since; a value of
    ``expected`` (parameter → value) that differs says someone changed it.
    """
    if vehicle.telemetry.armed:
        return f"it is armed ({vehicle.telemetry.mode_name})"
    ids = [f["log_id"] for f in manifest.get("flights", []) if f.get("log_id") is not None]
    if ids and not vehicle.profile.log_ids_chronological:
        # Its ids follow a directory scan (PX4): a newer log is one written later.
        times = [f["log_utc"] for f in manifest.get("flights", []) if f.get("log_utc")]
        if times:
            entries = await vehicle.logs.list()
            newer = [e for e in entries if e.time_utc > max(times)]
            if newer:
                return (
                    f"it flew since the campaign (a log of {max(e.time_utc for e in newer)} UTC s)"
                )
    elif ids:
        entries = await vehicle.logs.list()
        newer = [e.id for e in entries if e.id > max(ids)]
        if newer:
            return f"it flew since the campaign (log {max(newer)} is newer than its log {max(ids)})"
    for name, value in expected.items():
        now = await vehicle.param.get(name)
        if abs(now - value) > 1e-6 * max(1.0, abs(value)):
            return f"{name} is {now:g}, the campaign left {value:g}"
    return None
