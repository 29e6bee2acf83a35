"""The two gimbals of the virtual transmitter (mode 2: throttle and yaw on the left)."""

from __future__ import annotations

from rich.style import Style
from rich.text import Text
from textual.widget import Widget

FRAME = Style(color="#7f8c99")
MARKER = Style(color="#ffd000", bold=True)
CENTRE = Style(color="#4a5561")


def gimbal(width: int, height: int, x: float, y: float) -> list[list[tuple[str, Style]]]:
    """Cells of one boxed gimbal with the stick at ``x`` (right +1) and ``y`` (up +1).

    Parameters
    ----------
    width, height : int
        Outer size in cells, frame included (at least 3 × 3).
    x, y : float
        Stick position, −1…1 each.
    """
    iw, ih = max(width - 2, 1), max(height - 2, 1)
    mx = round((min(max(x, -1.0), 1.0) + 1) / 2 * (iw - 1))
    my = round((1 - min(max(y, -1.0), 1.0)) / 2 * (ih - 1))
    rows = [[("┌", FRAME)] + [("─", FRAME)] * iw + [("┐", FRAME)]]
    for j in range(ih):
        row = [("│", FRAME)]
        for i in range(iw):
            if (i, j) == (mx, my):
                row.append(("●", MARKER))
            elif i == (iw - 1) // 2 and j == (ih - 1) // 2:
                row.append(("+", CENTRE))
            else:
                row.append((" ", FRAME))
        rows.append(row + [("│", FRAME)])
    rows.append([("└", FRAME)] + [("─", FRAME)] * iw + [("┘", FRAME)])
    return rows


class StickDisplay(Widget):
    """Both sticks and their values: left throttle/yaw, right pitch/roll."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.values = (0.0, 0.0, 0.0, 0.0)

    def set_sticks(self, roll: float, pitch: float, yaw: float, throttle: float) -> None:
        """Show new stick positions (roll, pitch, yaw −1…1, throttle 0…1)."""
        values = (roll, pitch, yaw, throttle)
        if values != self.values:
            self.values = values
            self.refresh()

    def render(self) -> Text:
        w, h = self.size.width, self.size.height
        roll, pitch, yaw, thr = self.values
        label = f"T{thr * 100:3.0f}% Y{yaw:+.1f} R{roll:+.1f} P{pitch:+.1f}"
        text = Text(no_wrap=True, overflow="crop")
        box_h = max(h - 1, 3)
        box_w = max(min((w - 1) // 2, 2 * box_h + 3), 3)
        # Forward on the right stick lowers the nose: up on the picture is pitch < 0.
        left = gimbal(box_w, box_h, yaw, 2 * thr - 1)
        right = gimbal(box_w, box_h, roll, -pitch)
        for j in range(box_h):
            for c, st in left[j]:
                text.append(c, st)
            text.append(" ")
            for c, st in right[j]:
                text.append(c, st)
            text.append("\n")
        text.append(label[:w])
        return text
