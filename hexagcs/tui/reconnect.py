"""The UI through a lost link: stop the sticks, keep calling, start again clean.

:class:`LinkWatch` looks at the vehicle's heartbeat a few times a second. Once the link
counts as lost (:data:`hexagcs.tui.widgets.linkstatus.STALE_S` without a heartbeat) it
stops the RC override stream, so that no stick the pilot set before the loss reaches the
vehicle later, and sends its heartbeat faster, so that a vehicle that only answers those
who spoke first (a restarted ``hexa-sitl`` on ``udpout``) finds this ground station
again at once. When heartbeats come back it asks for the telemetry again (a restarted
vehicle has forgotten every rate it was asked for), puts the sticks at neutral with the
throttle at :func:`safe_throttle`, and only then streams the override again.

The screens stay as they are throughout; the status line says LOST.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from hexagcs.errors import HexaError
from hexagcs.tui.transmitter import MID_THROTTLE
from hexagcs.tui.widgets.linkstatus import GOOD_S, STALE_S

if TYPE_CHECKING:
    from hexagcs.tui.app import HexaApp

#: How often the link is looked at (Hz); also the heartbeat rate while it is lost.
WATCH_HZ = 4.0


def safe_throttle(armed: bool, mode: str, manual_throttle_modes: tuple[str, ...], hover: float):
    """Throttle stick (0…1) to come back to after a lost link.

    Disarmed: zero, where every mode lets the vehicle arm again and nothing spins up.
    Armed in a mode that holds altitude (ALT_HOLD, LOITER, LAND): mid stick, which holds
    it. Armed with manual throttle (STABILIZE, ACRO): the hover throttle, which neither
    drops the vehicle nor climbs it away.
    """
    if not armed:
        return 0.0
    if mode in manual_throttle_modes:
        return min(max(float(hover), 0.0), 1.0)
    return MID_THROTTLE


def link_lost(telemetry: Any) -> bool:
    """True when no heartbeat came for the status line's LOST threshold, counted in wall
    time and in the vehicle's own time: a vehicle slower than real time (a SITL on a
    loaded machine) that still talks is slow, not lost."""
    age = telemetry.heartbeat_age
    return math.isfinite(age) and telemetry.heartbeat_missing(STALE_S)


async def request_telemetry(
    vehicle: Any, rates_hz: Mapping[int, float], *, profile: bool = True
) -> None:
    """Ask for ``rates_hz`` (message id → Hz) and, with ``profile``, for the telemetry
    the vehicle's profile needs (:func:`hexagcs.vehicle.connect` asked for that already).

    A rate the vehicle refuses or does not answer is skipped: the telemetry then stays
    as the vehicle sends it, and the screens show what is missing.
    """
    if profile:
        with contextlib.suppress(HexaError):
            await vehicle.profile.request_streams(vehicle)
    for msg_id, hz in rates_hz.items():
        with contextlib.suppress(HexaError):
            await vehicle.action.set_message_interval(msg_id, hz)


class LinkWatch:
    """Lost-link handling of one :class:`~hexagcs.tui.app.HexaApp`.

    Parameters
    ----------
    app : HexaApp
        Whose vehicle, transmitter and RC streamer are handled.

    Attributes
    ----------
    lost : bool
        The link is lost now.
    losses, returns : int
        Times it was lost and came back (for the notes and tests).
    """

    def __init__(self, app: HexaApp) -> None:
        self.app = app
        self.lost = False
        self.losses = 0
        self.returns = 0
        self._rc_was_running = False
        self._restoring = False
        self._sent_at_loss = 0
        self._suspect = False
        #: RC overrides sent between the loss and the last return (0 unless a bug).
        self.sent_while_lost = 0

    def check(self) -> None:
        """Look at the link now (the app calls it at :data:`WATCH_HZ`)."""
        vehicle = self.app.vehicle
        if vehicle is None:
            return
        age = vehicle.telemetry.heartbeat_age
        if not self.lost:
            # Lost only when two looks in a row say so: after a stall of the UI's own
            # loop the heartbeats that came meanwhile may still wait in the socket, and
            # the loop reads it between two looks.
            suspect, self._suspect = self._suspect, link_lost(vehicle.telemetry)
            if suspect and self._suspect:
                self._on_lost(vehicle)
        else:
            if age <= GOOD_S:
                if not self._restoring:
                    self._restoring = True
                    self.app.run_worker(self._on_return(vehicle), group="reconnect")
            else:
                vehicle.send_heartbeat()

    def _on_lost(self, vehicle: Any) -> None:
        self.lost = True
        self.losses += 1
        self._rc_was_running = vehicle.manual.running
        self.app.run_worker(self._stop_sticks(vehicle), group="reconnect")
        vehicle.send_heartbeat()
        self.app.note(
            "link LOST: sticks stopped; waiting for the vehicle to come back at "
            f"{self.app.address or 'the local vehicle'}",
            3,
        )

    async def _stop_sticks(self, vehicle: Any) -> None:
        # Without release: the channels' 0 would be as stale as the sticks by the return.
        await vehicle.manual.stop(release=False)
        self._sent_at_loss = vehicle.manual.sent

    async def _on_return(self, vehicle: Any) -> None:
        from hexagcs.tui.app import STREAM_RATES_HZ

        try:
            tm = vehicle.telemetry
            hover = vehicle.profile.hover_throttle(None, vehicle.param.values())
            throttle = safe_throttle(
                tm.armed, tm.mode_name, vehicle.profile.manual_throttle_modes, hover
            )
            self.app.transmitter.centre(throttle=throttle)
            self.sent_while_lost = vehicle.manual.sent - self._sent_at_loss
            campaign = self.app.campaign_worker
            flying_campaign = campaign is not None and campaign.is_running
            if self._rc_was_running and not flying_campaign and self.app.vehicle is vehicle:
                self.app.resume_rc()
            # The sticks first: a vehicle in the air needs them more than the plots do.
            if self.app.stream_rates:
                await request_telemetry(vehicle, STREAM_RATES_HZ)
            self.returns += 1
            self.app.note(
                f"link back: sticks centred, throttle {throttle:.0%}, telemetry asked for again"
            )
        finally:
            self.lost = False
            self._restoring = False
