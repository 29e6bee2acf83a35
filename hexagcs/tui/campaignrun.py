"""Fly a campaign on the vehicle the UI is connected to.

:func:`fly_on_connected_vehicle` runs the campaign runner
(:func:`hexagcs.campaigns.runner.run_campaign`) over the UI's own connection
(``Options.vehicle``): whatever the address (a local SITL, ``udpout:`` to a vehicle, or
``udpin:`` where the vehicle speaks first and the port is the UI's), the flight goes
where the UI's link goes. It hands the runner the sticks: the UI's own RC override
streamer stops for the flight, so two streams do not fight over the channels, and starts
again, throttle at zero and sticks centred, once the runner is done.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hexagcs.errors import NoVehicleError

if TYPE_CHECKING:
    from hexagcs.campaigns.mission import Mission
    from hexagcs.campaigns.runner import CampaignResult, Progress
    from hexagcs.tui.app import HexaApp


async def fly_on_connected_vehicle(
    app: HexaApp,
    mission: Mission,
    out_dir: Path,
    progress: Callable[[Progress], None] | None = None,
    *,
    download_log: bool = True,
) -> CampaignResult:
    """Run ``mission`` with the campaign runner on the UI's vehicle, into ``out_dir``.

    Cancelling the awaiting task aborts the campaign: the runner levels the vehicle,
    lands it and keeps what was recorded (status "interrupted"). ``download_log`` False
    leaves the flight's log on the vehicle (the caller fetches what it needs of it).

    Raises
    ------
    HexaError
        What the runner raises (refused pre-flight, aborted for safety, failed).
    """
    from hexagcs.campaigns.runner import Options, run_campaign

    async with sticks_to_runner(app) as vehicle:
        return await run_campaign(
            mission,
            out_dir,
            Options(vehicle=vehicle, progress=progress, download_log=download_log),
        )


@contextlib.asynccontextmanager
async def sticks_to_runner(app: HexaApp) -> AsyncIterator[Any]:
    """The UI's vehicle, its RC override streamer stopped while the body flies it (the
    runner streams its own sticks); afterwards the keys have the sticks again, centred,
    throttle at zero.

    Raises
    ------
    NoVehicleError
        Without a connected vehicle.
    """
    vehicle = app.vehicle
    if vehicle is None:
        raise NoVehicleError("no vehicle connected")
    await app.pause_rc()
    try:
        yield vehicle
    finally:
        app.transmitter.centre(throttle=0.0)
        app.resume_rc()
