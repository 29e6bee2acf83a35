"""Live plots of one axis: measured angle or rate against its set-point (plotext)."""

from __future__ import annotations

import math

from textual_plotext import PlotextPlot

from hexagcs.tui.history import PAIRS, AttitudeHistory

WINDOW_S = 10.0
MEASURED_COLOR = "cyan"
TARGET_COLOR = "orange"
UNITS = {"angle": "°", "rate": "°/s"}


def thin(t: list[float], v: list[float], most: int) -> tuple[list[float], list[float]]:
    """Every k-th sample so that at most about ``most`` remain (the newest always kept)."""
    if len(t) <= most:
        return t, v
    k = math.ceil(len(t) / most)
    start = (len(t) - 1) % k  # count back from the newest sample
    return t[start::k], v[start::k]


class AxisPlot(PlotextPlot):
    """The last :data:`WINDOW_S` seconds of one axis (roll, pitch or yaw).

    Parameters
    ----------
    history : AttitudeHistory
        Where the samples come from.
    axis : str
        ``"roll"``, ``"pitch"`` or ``"yaw"``.
    quantity : str
        ``"angle"`` or ``"rate"``; :meth:`set_quantity` changes it.
    """

    def __init__(
        self,
        history: AttitudeHistory,
        axis: str,
        quantity: str = "rate",
        *,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        super().__init__(id=id, classes=classes)
        self.history = history
        self.axis = axis
        self.quantity = quantity
        self._drawn_at = -1.0

    def set_quantity(self, quantity: str) -> None:
        """Plot angles or rates from now on."""
        self.quantity = quantity
        self._drawn_at = -1.0
        self.redraw()

    def redraw(self) -> None:
        """Rebuild the plot from the history (cheap to skip when nothing arrived)."""
        if self.history.latest_t == self._drawn_at and self._drawn_at >= 0:
            return
        self._drawn_at = self.history.latest_t
        measured, target = PAIRS[(self.axis, self.quantity)]
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        # Two points per braille column is all the plot can show; plotext's cost grows
        # with the points it joins, so thin the 50 Hz series to that.
        most = max(2 * self.size.width, 20)
        tm, vm = thin(*self.history.window(measured, WINDOW_S), most)
        ts, vs = thin(*self.history.window(target, WINDOW_S), most)
        if ts:
            plt.plot(ts, vs, color=TARGET_COLOR, marker="braille")
        if tm:
            plt.plot(tm, vm, color=MEASURED_COLOR, marker="braille")
        now = vm[-1] if vm else math.nan
        sp = vs[-1] if vs else math.nan
        unit = UNITS[self.quantity]
        plt.title(f"{self.axis} {self.quantity} {now:+.1f}{unit} sp {sp:+.1f}{unit}")
        plt.xlim(-WINDOW_S, 0.0)
        lo = min(vm + vs, default=-1.0)
        hi = max(vm + vs, default=1.0)
        # A floor on the span keeps hover noise from filling the plot.
        span = max(hi - lo, 10.0 if self.quantity == "rate" else 4.0)
        mid = (hi + lo) / 2
        plt.ylim(mid - span / 2 * 1.1, mid + span / 2 * 1.1)
        plt.xticks([])
        plt.yfrequency(3)
        self.refresh()
