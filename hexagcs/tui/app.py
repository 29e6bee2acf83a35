"""The Textual application behind ``hexagcs fly``.

:class:`HexaApp` owns what every screen shares: the vehicle connection (made in a
worker, so the UI is up while a local SITL starts), the virtual transmitter and the RC
override streamer, the attitude history for the plots, and the ground station's notes.
Every network operation runs in an asyncio task or worker; screens only read the
telemetry's latest values.
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from textual.app import App
from textual.binding import Binding

from hexagcs.errors import HexaError
from hexagcs.link.mav import M
from hexagcs.tui.history import AttitudeHistory
from hexagcs.tui.notes import Notes
from hexagcs.tui.reconnect import WATCH_HZ, LinkWatch, request_telemetry
from hexagcs.tui.screens.campaign import CampaignScreen
from hexagcs.tui.screens.dialogs import ConfirmScreen
from hexagcs.tui.screens.flight import FlightScreen
from hexagcs.tui.screens.help import HelpScreen
from hexagcs.tui.screens.logs import LogsScreen
from hexagcs.tui.screens.params import ParamsScreen
from hexagcs.tui.screens.tuning import TuningScreen
from hexagcs.tui.transmitter import Transmitter

#: Telemetry rates asked of the vehicle (Hz): attitude and set-points fast enough for
#: the rate plots, the rest at the screen's refresh rate.
STREAM_RATES_HZ = {
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 50.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 10.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
}
RC_RATE_HZ = 50.0
CONNECT_TIMEOUT_S = 10.0

Vehicle = Any  # hexagcs.vehicle.Vehicle, imported lazily with the link stack


class HexaApp(App):
    """Ground station UI.

    Parameters
    ----------
    address : str, optional
        Vehicle address (``udpout:HOST:PORT`` …); without one a local ``hexa-sitl`` is
        started and stopped again on exit.
    speedup : float
        ``--speedup`` of the local vehicle.
    state_dir : str or Path, optional
        State directory of the local vehicle (a temporary one by default).
    missions_dir : Path, optional
        Where the campaign screen looks for ``*.toml`` missions (``./missions``).
    stream_rates : bool
        Ask the vehicle for the telemetry rates of :data:`STREAM_RATES_HZ`.
    """

    CSS_PATH = "app.tcss"
    TITLE = "hexagcs"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = [
        Binding("f1", "help", "Help"),
        Binding("question_mark", "help", "Help", show=False),
        Binding("f2", "switch_mode('flight')", "Fly"),
        Binding("f3", "switch_mode('params')", "Param"),
        Binding("f4", "switch_mode('logs')", "Logs"),
        Binding("f5", "switch_mode('campaign')", "Camp"),
        Binding("f6", "switch_mode('tuning')", "Tune"),
        Binding("f8", "export", "Export"),
        Binding("ctrl+q", "quit", "Quit", priority=True),
    ]
    MODES = {
        "flight": FlightScreen,
        "params": ParamsScreen,
        "logs": LogsScreen,
        "campaign": CampaignScreen,
        "tuning": TuningScreen,
    }
    DEFAULT_MODE = "flight"

    def __init__(
        self,
        address: str | None = None,
        *,
        speedup: float | str = 1.0,
        state_dir: str | Path | None = None,
        missions_dir: str | Path | None = None,
        stream_rates: bool = True,
    ) -> None:
        super().__init__()
        self.address = address
        # Designs the campaign screen hands over to the tuning screen (Ctrl+G there).
        self.proposed: list | None = None
        # The mission file last flown on the campaign screen (the autotune proposes it).
        self.picked_mission: Path | None = None
        self.speedup = speedup
        self.state_dir = state_dir
        self.missions_dir = Path(missions_dir) if missions_dir is not None else Path("missions")
        self.stream_rates = stream_rates
        self.vehicle: Vehicle | None = None
        self.connection_state = "connecting…"
        self.connect_error: str | None = None
        self.transmitter = Transmitter()
        self.history = AttitudeHistory()
        self.notes = Notes()
        self._history_sub: Any = None
        #: The campaign flying now (a worker of the campaign screen), for the emergency key.
        self.campaign_worker: Any = None
        self.link_watch = LinkWatch(self)
        self.last_export: list[Path] = []

    # -- connection --------------------------------------------------------------------

    def on_mount(self) -> None:
        self.connect_vehicle()
        self.set_interval(1.0 / WATCH_HZ, self.link_watch.check)

    def connect_vehicle(self) -> None:
        """Connect in the background (the UI stays live while a local SITL starts)."""
        self.run_worker(self._connect(), name="connect", group="connect", exclusive=True)

    async def _connect(self) -> None:
        from hexagcs.vehicle import connect

        if self.address is None:
            self.connection_state = "starting local hexa-sitl…"
        else:
            self.connection_state = f"connecting to {self.address}…"
        try:
            vehicle = await connect(
                self.address,
                timeout=CONNECT_TIMEOUT_S,
                speedup=self.speedup,
                state_dir=self.state_dir,
            )
        except HexaError as exc:
            self.connect_error = str(exc)
            self.connection_state = f"no vehicle: {exc}"
            self.note(self.connection_state, 3)
            self.notify(str(exc), title="No vehicle", severity="error", timeout=10)
            return
        self.vehicle = vehicle
        self._history_sub = vehicle.subscribe(
            self.history.on_message, ("ATTITUDE", "ATTITUDE_TARGET")
        )
        self.resume_rc()
        where = "local hexa-sitl" if vehicle.sitl is not None else self.address
        self.connection_state = f"connected to {where}"
        self.note(self.connection_state)
        if self.stream_rates:
            await request_telemetry(vehicle, STREAM_RATES_HZ, profile=False)

    def _on_rc_send(self, sticks: Any, _t: float) -> None:
        # Called by the streamer before each override: the transmitter's spring-back
        # advances at the streaming rate, independent of the screen refresh.
        sticks.set(*self.transmitter.update())

    @property
    def rc_active(self) -> bool:
        """True while the keys fly the vehicle (the override streamer runs)."""
        return self.vehicle is not None and self.vehicle.manual.running

    def resume_rc(self) -> None:
        """Stream the transmitter's sticks as RC override at :data:`RC_RATE_HZ`."""
        if self.vehicle is not None and not self.vehicle.manual.running:
            self.vehicle.manual.start(rate_hz=RC_RATE_HZ, on_send=self._on_rc_send)

    async def pause_rc(self) -> None:
        """Stop streaming without releasing the channels (someone else takes over)."""
        if self.vehicle is not None:
            await self.vehicle.manual.stop(release=False)

    async def on_unmount(self) -> None:
        await self.close_vehicle()

    async def close_vehicle(self) -> None:
        """Release the RC channels, close the link, stop a local vehicle."""
        vehicle, self.vehicle = self.vehicle, None
        if vehicle is None:
            return
        if self._history_sub is not None:
            self._history_sub.cancel()
        with contextlib.suppress(Exception):
            await vehicle.manual.stop(release=True)
        await vehicle.close()

    # -- helpers for screens -----------------------------------------------------------

    def note(self, text: str, severity: int = 6) -> None:
        """Record a line for the message logs of the screens."""
        self.notes.add(text, severity)

    def vehicle_task(
        self,
        label: str,
        factory: Callable[[Vehicle], Awaitable[Any]],
        on_done: Callable[[Any], None] | None = None,
    ) -> None:
        """Run ``factory(vehicle)`` in a worker; note success or the refusal's reason."""
        vehicle = self.vehicle
        if vehicle is None:
            self.note(f"{label}: no vehicle", 4)
            self.notify(f"{label}: no vehicle", severity="warning")
            return

        async def job() -> None:
            try:
                result = await factory(vehicle)
            except HexaError as exc:
                self.note(str(exc), 4)
                self.notify(str(exc), title=label, severity="warning", timeout=6)
                return
            self.note(f"{label}: ok")
            if on_done is not None:
                on_done(result)

        self.run_worker(job(), name=label, group="actions")

    # -- actions -----------------------------------------------------------------------

    def action_export(self) -> None:
        """Save the screen as SVG (and its data as CSV) under ``exports/``."""
        from hexagcs.tui.export import export_screen

        try:
            paths = export_screen(self)
        except OSError as exc:
            self.notify(f"export failed: {exc.strerror or exc}", severity="error")
            return
        self.last_export = paths
        self.note("exported " + ", ".join(str(p) for p in paths))
        self.notify("\n".join(str(p) for p in paths), title="Exported", timeout=4)

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    async def action_quit(self) -> None:
        """Quit; while a campaign flies, only after landing it (confirmed first)."""
        worker = self.campaign_worker
        if worker is None or not worker.is_running:
            self.exit()
            return

        def done(yes: bool | None) -> None:
            if yes:
                self.run_worker(self._land_and_quit(worker), group="quit", exclusive=True)

        # Quitting would cut the runner off mid-flight (it may have switched the
        # vehicle's RC timeout off), so the vehicle is landed first.
        self.push_screen(
            ConfirmScreen("A campaign is flying. Abort it, land, then quit?", "Land and quit"),
            done,
        )

    async def _land_and_quit(self, worker: Any) -> None:
        self.note("quitting: the campaign is aborted and the vehicle lands first", 4)
        worker.cancel()
        with contextlib.suppress(Exception):
            await worker.wait()
        self.exit()
