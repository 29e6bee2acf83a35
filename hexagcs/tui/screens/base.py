"""What every screen has: the status line kept current, and access to the app."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from rich.text import Text
from textual.screen import Screen
from textual.timer import Timer
from textual.widgets import Static

from hexagcs.tui.widgets.linkstatus import LinkStatus

if TYPE_CHECKING:
    from hexagcs.tui.app import HexaApp
    from hexagcs.vehicle import Vehicle

STATUS_HZ = 4.0


class HexaScreen(Screen):
    """Base of the app's screens: :attr:`hexa` and a :class:`LinkStatus` updater.

    Subclasses yield a ``LinkStatus(id="status")``; :meth:`refresh_status` keeps it
    current (the flight screen calls it from its own, faster refresh).
    """

    #: Refresh the status line on a timer of its own (off for the flight screen).
    STATUS_TIMER = True
    #: Id of the screen's one-line result (a Static) that :meth:`show_result` writes.
    RESULT_LINE = ""

    def __init__(self) -> None:
        super().__init__()
        self._screen_timers: list[Timer] = []

    @property
    def hexa(self) -> HexaApp:
        return self.app  # type: ignore[return-value]

    def every(self, period: float, callback: Callable[[], object]) -> Timer:
        """A repeating timer that runs only while this screen is showing."""
        timer = self.set_interval(period, callback)
        self._screen_timers.append(timer)
        return timer

    def on_mount(self) -> None:
        if self.STATUS_TIMER:
            self.every(1.0 / STATUS_HZ, self.refresh_status)
        self.refresh_status()

    def on_screen_suspend(self) -> None:
        # Another screen is showing: redrawing what nobody sees would only take time
        # from the one that is.
        for timer in self._screen_timers:
            timer.pause()

    def on_screen_resume(self) -> None:
        for timer in self._screen_timers:
            timer.resume()

    def show_result(self, text: str, style: str = "") -> None:
        """The screen's result line: what the last operation did, or is doing."""
        self.query_one(f"#{self.RESULT_LINE}", Static).update(Text(text, style=style))

    def vehicle_or_say(self) -> Vehicle | None:
        """The connected vehicle; without one, say so on the result line and return None."""
        vehicle = self.hexa.vehicle
        if vehicle is None:
            self.show_result("no vehicle connected", "yellow")
        return vehicle

    def refresh_status(self) -> None:
        """Show the link state (or the connection state before there is a vehicle)."""
        status = self.query_one(LinkStatus)
        vehicle = self.hexa.vehicle
        if vehicle is None:
            status.set_state(self.hexa.connection_state)
        else:
            status.update_from(vehicle.telemetry, vehicle.profile.label)
