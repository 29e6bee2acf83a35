"""Motor outputs as vertical bars, one per motor, from SERVO_OUTPUT_RAW."""

from __future__ import annotations

from collections.abc import Sequence

from rich.style import Style
from rich.text import Text
from textual.widget import Widget

PWM_MIN = 1000
PWM_MAX = 2000
BLOCKS = " ▁▂▃▄▅▆▇█"
BAR = Style(color="#3fb950")
HIGH = Style(color="#f85149")  # near saturation: the mixer has no margin left
LABEL = Style(color="#7f8c99")


def bar_column(fraction: float, height: int) -> list[str]:
    """Cells of one bar from top to bottom, eighth-block resolution."""
    eighths = round(min(max(fraction, 0.0), 1.0) * height * 8)
    cells = []
    for row in range(height):
        level = eighths - (height - 1 - row) * 8  # eighths left for this row
        cells.append(BLOCKS[min(max(level, 0), 8)])
    return cells


class MotorBars(Widget):
    """Bars of the motor PWM (1000–2000 µs) and the throttle of the vehicle."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.outputs: tuple[int, ...] = ()
        self.throttle = 0

    def set_outputs(self, outputs: Sequence[int], throttle: int) -> None:
        """Show motor PWMs (µs; zeros for unused outputs) and throttle (percent)."""
        used = tuple(int(v) for v in outputs if v > 0)
        if used != self.outputs or throttle != self.throttle:
            self.outputs, self.throttle = used, int(throttle)
            self.refresh()

    def render(self) -> Text:
        w, h = self.size.width, self.size.height
        text = Text(no_wrap=True, overflow="crop")
        outs = self.outputs or (0,) * 6
        bar_h = max(h - 1, 1)
        cols = [
            bar_column((v - PWM_MIN) / (PWM_MAX - PWM_MIN), bar_h) if v else [" "] * bar_h
            for v in outs
        ]
        # Column pitch: up to 4 cells, leaving room for the throttle label.
        step = max(min((w - 9) // max(len(outs), 1), 4), 2)
        for row in range(bar_h):
            for v, col in zip(outs, cols, strict=True):
                style = HIGH if v >= PWM_MAX - 50 else BAR
                text.append((col[row] * (step - 1)).ljust(step), style)
            text.append("\n")
        labels = "".join(str(i + 1).ljust(step) for i in range(len(outs)))
        text.append(f"{labels}thr {self.throttle:3d}%"[:w], LABEL)
        return text
