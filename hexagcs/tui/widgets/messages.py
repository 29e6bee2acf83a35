"""The vehicle's STATUSTEXT messages, newest last, coloured by severity."""

from __future__ import annotations

import time
from collections.abc import Iterable

from rich.style import Style
from rich.text import Text
from textual.widget import Widget

from hexagcs.link.telemetry import StatusText
from hexagcs.tui.notes import Note

KEEP = 100
#: MAV_SEVERITY 0–7 (emergency … debug) → colour.
SEVERITY_STYLES = {
    0: Style(color="#ff4d4d", bold=True),
    1: Style(color="#ff4d4d", bold=True),
    2: Style(color="#ff4d4d"),
    3: Style(color="#ff7b72"),
    4: Style(color="#e3b341"),
    5: Style(color="#79c0ff"),
    6: Style(color="#c9d1d9"),
    7: Style(color="#7f8c99"),
}


class MessageLog(Widget):
    """Last messages of the vehicle plus the ground station's own notes.

    Notes go to the same list so that the pilot reads refusals (from the vehicle) and
    what the ground station did about them in one place, in order.
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.lines: list[tuple[float, int, str]] = []  # (wall time, severity, text)
        self._last_seq = 0
        self._last_note = 0

    def add_texts(self, texts: Iterable[StatusText]) -> None:
        """Append vehicle messages not shown yet (by their sequence number)."""
        added = False
        for t in texts:
            if t.seq > self._last_seq:
                self.lines.append((t.wall_time, t.severity, t.text))
                self._last_seq = t.seq
                added = True
        if added:
            self._trim()

    def note(self, text: str, severity: int = 6) -> None:
        """Append a line from the ground station itself."""
        self.lines.append((time.time(), severity, f"» {text}"))
        self._trim()

    def add_notes(self, notes: Iterable[Note]) -> None:
        """Append the ground station's notes not shown yet (by their sequence number)."""
        added = False
        for n in notes:
            if n.seq > self._last_note:
                self.lines.append((n.wall_time, n.severity, f"» {n.text}"))
                self._last_note = n.seq
                added = True
        if added:
            self._trim()

    def _trim(self) -> None:
        del self.lines[:-KEEP]
        self.refresh()

    def render(self) -> Text:
        h = max(self.size.height, 1)
        text = Text(no_wrap=True, overflow="ellipsis")
        shown = self.lines[-h:]
        for i, (wall, sev, line) in enumerate(shown):
            stamp = time.strftime("%H:%M:%S", time.localtime(wall))
            text.append(f"{stamp} ", Style(color="#7f8c99"))
            text.append(line, SEVERITY_STYLES.get(sev, SEVERITY_STYLES[6]))
            if i < len(shown) - 1:
                text.append("\n")
        if not shown:
            text.append("no messages yet", Style(color="#7f8c99", italic=True))
        return text
