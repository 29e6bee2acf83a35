"""The tuning screen's widgets: the axis bar and the table of one axis's gains."""

from __future__ import annotations

import math

from rich.style import Style
from rich.table import Table
from rich.text import Text
from textual.widget import Widget

from hexagcs.tui.gaintable import AXES, Gain, GainTable

SELECTED = Style(reverse=True)
PENDING = Style(color="#e3b341", bold=True)
DIFFER = Style(color="#ff4d4d", bold=True)
DIM = Style(color="#7f8c99")
LOOP_LABEL = {"rate": "rate", "angle": "angle"}


def format_gain(value: float) -> str:
    """A gain with the digits a float32 parameter holds, "–" before it is known."""
    return f"{value:.5g}" if math.isfinite(value) else "–"


def format_limit(dps: float) -> str:
    """A rate limit in deg/s: "none" for no limit, "?" where it is not known."""
    if math.isnan(dps):
        return "?"
    return "none" if math.isinf(dps) else f"{dps:g}°/s"


class AxisBar(Widget):
    """Which axis is shown, the lock, the step size and every axis's rate limit."""

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._text = Text("")

    def show(self, axis: str, table: GainTable, limits: dict[str, float]) -> None:
        t = Text(no_wrap=True, overflow="crop")
        for a in AXES:
            t.append(f" {a.upper() if a == axis else a} ", SELECTED if a == axis else DIM)
        t.append("  lock roll+pitch ")
        t.append("ON" if table.locked else "off", PENDING if table.locked else DIM)
        t.append(f"  step {table.step:.0%}\n")
        t.append(" rate limit ", DIM)
        t.append("  ".join(f"{a} {format_limit(limits.get(a, math.nan))}" for a in AXES))
        if t.plain != self._text.plain:
            self._text = t
            self.refresh()

    def render(self) -> Text:
        return self._text


class GainsView(Widget):
    """One axis's gains: parameter, opened value, value shown and the vehicle's."""

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._rows: list[Gain] = []
        self._selected = 0

    def show(self, rows: list[Gain], selected: int) -> None:
        """Draw ``rows`` with row ``selected`` highlighted."""
        self._rows, self._selected = list(rows), selected
        self.refresh()

    def render(self) -> Table:
        table = Table(box=None, expand=True, padding=(0, 1), header_style="bold")
        for col, justify in (
            ("loop", "left"),
            ("term", "left"),
            ("parameter", "left"),
            ("opened", "right"),
            ("value", "right"),
            ("vehicle", "right"),
        ):
            table.add_column(col, justify=justify, no_wrap=True)
        if not self._rows:
            table.add_row("", "", Text("no gains known for this axis", DIM), "", "", "")
        for i, g in enumerate(self._rows):
            value_style = PENDING if g.pending else Style()
            vehicle_style = DIFFER if g.pending and math.isfinite(g.vehicle) else DIM
            mark = "▶" if i == self._selected else " "
            table.add_row(
                f"{mark} {LOOP_LABEL[g.loop]}",
                g.term.upper(),
                g.name,
                format_gain(g.opened),
                Text(format_gain(g.value) + ("*" if g.pending else " "), value_style),
                Text(format_gain(g.vehicle), vehicle_style),
                style=SELECTED if i == self._selected else None,
            )
        return table
