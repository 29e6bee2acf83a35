"""What every screen has: the status line kept current, and access to the app."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from textual.screen import Screen
from textual.timer import Timer

from hexagcs.tui.widgets.linkstatus import LinkStatus

if TYPE_CHECKING:
    from hexagcs.tui.app import HexaApp

STATUS_HZ = 4.0


class HexaScreen(Screen):
    """Base of the app's screens: :attr:`hexa` and a :class:`LinkStatus` updater.

    Subclasses yield a ``LinkStatus(id="status")``; :meth:`refresh_status` keeps it
    current (the flight screen calls it from its own, faster refresh).
    """

    #: Refresh the status line on a timer of its own (off for the flight screen).
    STATUS_TIMER = True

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

    def refresh_status(self) -> None:
        """Show the link state (or the connection state before there is a vehicle)."""
        status = self.query_one(LinkStatus)
        vehicle = self.hexa.vehicle
        if vehicle is None:
            status.set_state(self.hexa.connection_state)
        else:
            status.update_from(vehicle.telemetry)
