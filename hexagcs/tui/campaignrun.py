"""Fly a campaign on the vehicle the UI is connected to.

The campaign runner (:func:`hexagcs.campaigns.runner.run_campaign`) opens its own
connection; :func:`fly_on_connected_vehicle` points it at the UI's vehicle (the local
SITL's address, or the one the UI was given) and hands it the sticks: the UI's own RC
override streamer stops for the flight, so two streams do not fight over the channels,
and starts again, throttle at zero and sticks centred, once the runner is done.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from hexagcs.errors import NoVehicleError

if TYPE_CHECKING:
    from hexagcs.campaigns.mission import Mission
    from hexagcs.campaigns.runner import CampaignResult, Progress
    from hexagcs.tui.app import HexaApp


def vehicle_address(app: HexaApp) -> str:
    """Address a second connection reaches the UI's vehicle at."""
    vehicle = app.vehicle
    if vehicle is None:
        raise NoVehicleError("no vehicle connected")
    if vehicle.sitl is not None:
        return vehicle.sitl.address
    if app.address is None:
        raise NoVehicleError("the vehicle's address is unknown")
    return app.address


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

    address = vehicle_address(app)
    await app.pause_rc()
    try:
        return await run_campaign(
            mission, out_dir, Options(address=address, progress=progress, download_log=download_log)
        )
    finally:
        app.transmitter.centre(throttle=0.0)
        app.resume_rc()
