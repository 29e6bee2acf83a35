"""Artificial horizon drawn with text cells.

Each cell is split into an upper and a lower half with the half-block character "▀"
(foreground = upper half, background = lower half), which doubles the vertical
resolution; a terminal cell is about twice as tall as it is wide, so half-cells make the
picture roughly square and the horizon's slope equals the bank angle.
"""

from __future__ import annotations

import math

from rich.style import Style
from rich.text import Text
from textual.widget import Widget

SKY = "#2f6fb0"
GROUND = "#8a5a2b"
#: Pitch shown over the half height of the indicator (degrees); beyond it the horizon
#: leaves the picture, as on a real attitude indicator.
PITCH_RANGE_DEG = 30.0


def horizon_cells(
    width: int, height: int, roll: float, pitch: float
) -> list[list[tuple[bool, bool]]]:
    """Sky (True) or ground (False) of the upper and lower half of every cell.

    Parameters
    ----------
    width, height : int
        Size in cells.
    roll, pitch : float
        Attitude in radians (roll right and nose up positive).

    Returns
    -------
    list of list of (bool, bool)
        ``rows[y][x] = (upper_is_sky, lower_is_sky)``.
    """
    rows: list[list[tuple[bool, bool]]] = []
    half_rows = 2 * height  # vertical resolution in half-cells
    cx = (width - 1) / 2.0
    cy = half_rows / 2.0
    # Nose up moves the horizon down the picture.
    offset = math.degrees(pitch) / PITCH_RANGE_DEG * (half_rows / 2.0)
    # Banking right makes the world turn the other way: the horizon rises on the right.
    # A column is as wide as a half-cell is tall, so the slope in half-rows per column
    # is the tangent of the bank angle.
    slope = math.tan(max(-1.5, min(1.5, roll)))
    for y in range(height):
        row = []
        for x in range(width):
            horizon = cy + offset - slope * (x - cx)
            upper = (2 * y + 0.5) < horizon
            lower = (2 * y + 1.5) < horizon
            row.append((upper, lower))
        rows.append(row)
    return rows


class Horizon(Widget):
    """Attitude indicator: sky, ground, a fixed aircraft symbol and the angles."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.roll = 0.0
        self.pitch = 0.0

    def set_attitude(self, roll: float, pitch: float) -> None:
        """Show a new attitude (radians); redraws only when it changed visibly."""
        if abs(roll - self.roll) < 1e-3 and abs(pitch - self.pitch) < 1e-3:
            return
        self.roll, self.pitch = roll, pitch
        self.refresh()

    def render(self) -> Text:
        w, h = self.size.width, self.size.height
        if w <= 0 or h <= 0:
            return Text()
        cells = horizon_cells(w, h, self.roll, self.pitch)
        overlay = self._overlay(w, h)
        text = Text(no_wrap=True, overflow="crop")
        for y, row in enumerate(cells):
            for x, (upper, lower) in enumerate(row):
                top = SKY if upper else GROUND
                bottom = SKY if lower else GROUND
                ch = overlay.get((x, y))
                if ch is not None:
                    # Symbols sit on the colour of the cell's lower half.
                    text.append(ch, Style(color="#ffd000", bgcolor=bottom, bold=True))
                elif top == bottom:
                    text.append(" ", Style(bgcolor=top))
                else:
                    text.append("▀", Style(color=top, bgcolor=bottom))
            if y < h - 1:
                text.append("\n")
        return text

    def _overlay(self, w: int, h: int) -> dict[tuple[int, int], str]:
        out: dict[tuple[int, int], str] = {}

        def put(x: int, y: int, s: str) -> None:
            for i, c in enumerate(s):
                if 0 <= x + i < w and 0 <= y < h:
                    out[(x + i, y)] = c

        symbol = "──◆──" if w >= 9 else "◆"
        put((w - len(symbol)) // 2, h // 2, symbol)
        put(0, 0, f"R{math.degrees(self.roll):+4.0f}°")
        label = f"P{math.degrees(self.pitch):+4.0f}°"
        put(w - len(label), 0, label)
        return out
