"""The flight screen: instruments, live plots and keyboard flying.

Telemetry arrives at up to 50 Hz; this screen redraws at :data:`REFRESH_HZ` from the
latest state instead of on every message, so a busy link costs the terminal nothing
extra. The keys drive the app's :class:`~hexagcs.tui.transmitter.Transmitter`, which the
RC override streamer reads 50 times a second.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer

from hexagcs.tui.screens.base import HexaScreen
from hexagcs.tui.transmitter import MID_THROTTLE
from hexagcs.tui.widgets.horizon import Horizon
from hexagcs.tui.widgets.linkstatus import LinkStatus
from hexagcs.tui.widgets.messages import MessageLog
from hexagcs.tui.widgets.motors import MotorBars
from hexagcs.tui.widgets.plots import AxisPlot
from hexagcs.tui.widgets.sticks import StickDisplay

REFRESH_HZ = 10.0
#: Plots are the costliest widgets to draw; every PLOT_EVERY-th refresh redraws them.
PLOT_EVERY = 2
MODE_KEYS = {"1": "STABILIZE", "2": "ALT_HOLD", "3": "LOITER", "4": "LAND"}


class FlightScreen(HexaScreen):
    """Instruments and the virtual transmitter."""

    BINDINGS = [
        Binding("up", "stick('pitch', -1)", "Pitch fwd", show=False),
        Binding("down", "stick('pitch', 1)", "Pitch back", show=False),
        Binding("left", "stick('roll', -1)", "Roll left", show=False),
        Binding("right", "stick('roll', 1)", "Roll right", show=False),
        Binding("a", "stick('yaw', -1)", "Yaw left", show=False),
        Binding("d", "stick('yaw', 1)", "Yaw right", show=False),
        Binding("w", "throttle(1)", "Thr+", show=False),
        Binding("s", "throttle(-1)", "Thr-", show=False),
        Binding("z", "throttle_set(0)", "Thr 0", show=False),
        Binding("h", "throttle_set(0.5)", "Thr mid", show=False),
        Binding("c", "centre", "Centre", show=False),
        Binding("r", "arm", "Arm"),
        Binding("x", "disarm", "Disarm"),
        Binding("1", "mode('STABILIZE')", "Stab", show=False),
        Binding("2", "mode('ALT_HOLD')", "AltH", show=False),
        Binding("3", "mode('LOITER')", "Loit", show=False),
        Binding("4", "mode('LAND')", "Land", show=False),
        Binding("space", "emergency", "LAND!", key_display="␣", priority=True),
        Binding("g", "toggle_plots", "Plot"),
    ]

    STATUS_TIMER = False  # the instrument refresh updates the status line too

    def __init__(self) -> None:
        super().__init__()
        self._ticks = 0
        self.quantity = "rate"

    def compose(self) -> ComposeResult:
        history = self.hexa.history
        yield LinkStatus(id="status")
        with Horizontal(id="flight-main"):
            with Vertical(id="flight-left"):
                yield Horizon(id="horizon")
                yield StickDisplay(id="sticks")
                yield MotorBars(id="motors")
            with Vertical(id="flight-plots"):
                for axis in ("roll", "pitch", "yaw"):
                    yield AxisPlot(history, axis, self.quantity, id=f"plot-{axis}")
        yield MessageLog(id="messages")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        super().on_mount()
        self.every(1.0 / REFRESH_HZ, self.refresh_instruments)
        self.refresh_instruments()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self.refresh_instruments()

    # -- display -----------------------------------------------------------------------

    def refresh_instruments(self) -> None:
        """Copy the latest telemetry into the widgets (called at :data:`REFRESH_HZ`)."""
        self._ticks += 1
        hexa = self.hexa
        self.query_one(StickDisplay).set_sticks(*hexa.transmitter.sticks())
        log = self.query_one(MessageLog)
        log.add_notes(hexa.notes)
        self.refresh_status()
        vehicle = hexa.vehicle
        if vehicle is None:
            return
        tm = vehicle.telemetry
        self.query_one(Horizon).set_attitude(tm.attitude.roll, tm.attitude.pitch)
        self.query_one(MotorBars).set_outputs(tm.servo_outputs, tm.throttle)
        log.add_texts(tm.messages)
        if self._ticks % PLOT_EVERY == 0:
            for plot in self.query(AxisPlot):
                plot.redraw()

    # -- keys --------------------------------------------------------------------------

    def _sticks_free(self) -> bool:
        """False (and a hint) while a campaign has the sticks."""
        campaign = self.hexa.campaign_worker
        if campaign is not None and campaign.is_running:
            self.notify("a campaign has the sticks; Space aborts it", severity="warning")
            return False
        return True

    def action_stick(self, axis: str, direction: int) -> None:
        if self._sticks_free():
            self.hexa.transmitter.nudge(axis, direction)
            self.query_one(StickDisplay).set_sticks(*self.hexa.transmitter.sticks())

    def action_throttle(self, direction: int) -> None:
        if self._sticks_free():
            self.hexa.transmitter.throttle_step(direction)

    def action_throttle_set(self, value: float) -> None:
        if self._sticks_free():
            self.hexa.transmitter.set_throttle(value)

    def action_centre(self) -> None:
        self.hexa.transmitter.centre()

    def action_arm(self) -> None:
        self.hexa.vehicle_task("arm", lambda v: v.action.arm())

    def action_disarm(self) -> None:
        self.hexa.vehicle_task("disarm", lambda v: v.action.disarm())

    def action_mode(self, mode: str) -> None:
        self.hexa.vehicle_task(f"mode {mode}", lambda v: v.action.set_mode(mode))

    def action_emergency(self) -> None:
        """Level and land: sticks centred at once, then LAND."""
        # Throttle to mid, not zero: should LAND be refused, the vehicle then holds
        # altitude (ALT_HOLD, LOITER) or sinks slowly (STABILIZE) instead of dropping.
        self.hexa.transmitter.centre(throttle=MID_THROTTLE)
        self.hexa.note("EMERGENCY: sticks centred, LAND", 4)
        campaign = self.hexa.campaign_worker
        if campaign is not None and campaign.is_running:
            # The runner has the sticks: stopping it makes it level and land the vehicle.
            campaign.cancel()
        self.hexa.vehicle_task("LAND", lambda v: v.action.set_mode("LAND"))

    def action_toggle_plots(self) -> None:
        self.quantity = "angle" if self.quantity == "rate" else "rate"
        for plot in self.query(AxisPlot):
            plot.set_quantity(self.quantity)
