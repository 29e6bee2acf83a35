"""One status line: link health, autopilot, flight mode, arming, altitude, battery."""

from __future__ import annotations

import math

from rich.style import Style
from rich.text import Text
from textual.widget import Widget

from hexagcs.link.telemetry import Telemetry

#: Heartbeat age (s) up to which the link counts as good, then as stale; beyond, lost.
GOOD_S = 1.5
STALE_S = 4.0
OK = Style(color="#3fb950", bold=True)
WARN = Style(color="#e3b341", bold=True)
BAD = Style(color="#ff4d4d", bold=True)
DIM = Style(color="#7f8c99")
ARMED = Style(color="#000000", bgcolor="#ff7b72", bold=True)
DISARMED = Style(color="#3fb950", bold=True)


def link_style(heartbeat_age: float) -> tuple[str, Style]:
    """Label and style of the link for a heartbeat age in seconds."""
    if not math.isfinite(heartbeat_age):
        return "NO LINK", BAD
    if heartbeat_age <= GOOD_S:
        return "LINK", OK
    if heartbeat_age <= STALE_S:
        return "STALE", WARN
    return "LOST", BAD


class LinkStatus(Widget):
    """The top line of the flight screen (and a compact form for other screens)."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.state = "connecting…"
        self._text = Text(self.state, DIM)

    def set_state(self, state: str) -> None:
        """Show a connection state (before telemetry exists)."""
        self.state = state
        self._text = Text(state, DIM)
        self.refresh()

    def update_from(self, tm: Telemetry, autopilot: str = "") -> None:
        """Build the line from the telemetry now; ``autopilot`` names what flies it."""
        q = tm.link
        label, style = link_style(q.heartbeat_age)
        t = Text(no_wrap=True, overflow="crop")
        t.append(f"● {label}", style)
        age = f"{q.heartbeat_age:.1f}s" if math.isfinite(q.heartbeat_age) else "–"
        t.append(f" hb {age} loss {q.loss_percent:.1f}% ", DIM)
        if autopilot:
            t.append(f"{autopilot} ", DIM)
        t.append(f" {tm.mode_name or '?'} ", Style(bold=True, reverse=True))
        t.append(" ")
        t.append(" ARMED " if tm.armed else "DISARMED", ARMED if tm.armed else DISARMED)
        t.append(f"  alt {tm.altitude:5.1f} m  vz {tm.climb:+4.1f}", Style())
        if tm.battery_voltage is not None:
            t.append(f"  {tm.battery_voltage:4.1f} V", DIM)
        if t.plain != self._text.plain:
            self._text = t
            self.refresh()

    def render(self) -> Text:
        return self._text
