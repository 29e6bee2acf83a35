"""Plots of identification and tuning results: model against data, step responses."""

from __future__ import annotations

import math

import numpy as np
from textual_plotext import PlotextPlot

from hexagcs.tune.pipeline import AxisTune, validation_trace


def thin_array(t: np.ndarray, y: np.ndarray, most: int) -> tuple[list[float], list[float]]:
    """At most about ``most`` evenly spaced samples, as lists for plotext."""
    if len(t) > most:
        k = math.ceil(len(t) / most)
        t, y = t[::k], y[::k]
    return [float(x) for x in t], [float(x) for x in y]


class ResultPlot(PlotextPlot):
    """One axis's result: ``"validation"`` (measured vs model) or ``"step"``; or a rate
    step flown from the tuning screen (:meth:`show_flown`)."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.result: AxisTune | None = None
        self.kind = "validation"

    def show(self, result: AxisTune | None, kind: str | None = None) -> None:
        """Draw ``result`` (None clears the plot) as ``kind``."""
        self.result = result
        if kind is not None:
            self.kind = kind
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        r = self.result
        most = max(2 * self.size.width, 40)
        if r is None:
            plt.title("no results yet")
        elif self.kind == "validation":
            val_t, val_y, val_sim = validation_trace(r)
            if len(val_t):
                t, y = thin_array(val_t, np.degrees(val_y), most)
                _, ys = thin_array(val_t, np.degrees(val_sim), most)
                plt.plot(t, y, color="cyan", marker="braille", label="measured")
                plt.plot(t, ys, color="orange", marker="braille", label="model")
            fit = f"{r.fit:.1f} %" if r.fit is not None else "–"
            plt.title(f"{r.axis} validation: {r.model or '?'} fit {fit} (deg/s vs s)")
        else:
            if r.check is not None and len(r.check.t):
                t, yd = thin_array(r.check.t, r.check.y_designed, most)
                _, yf = thin_array(r.check.t, r.check.y_flown, most)
                plt.plot(t, yd, color="green", marker="braille", label="designed")
                plt.plot(t, yf, color="orange", marker="braille", label="as flown")
                plt.title(f"{r.axis} rate step, normalised (vs s)")
            else:
                plt.title(f"{r.axis}: {r.error or (r.warnings[-1] if r.warnings else 'no design')}")
        self.refresh()

    def show_flown(
        self,
        title: str,
        t: np.ndarray,
        y: np.ndarray,
        ref: np.ndarray,
        predicted: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Draw a flown step: the measured rate ``y`` beside its set-point ``ref`` (rad/s,
        shown in deg/s) against ``t`` (s), and ``predicted`` responses to the same
        set-point (label → rad/s), such as a design's."""
        self.result = None
        self.kind = "flown"
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        most = max(2 * self.size.width, 40)
        tt, yy = thin_array(t, np.degrees(y), most)
        _, rr = thin_array(t, np.degrees(ref), most)
        plt.plot(tt, rr, color="orange", marker="braille", label="set-point")
        plt.plot(tt, yy, color="cyan", marker="braille", label="measured")
        colors = ("green", "magenta")
        for (label, yp), color in zip((predicted or {}).items(), colors, strict=False):
            _, pp = thin_array(t, np.degrees(yp), most)
            plt.plot(tt, pp, color=color, marker="braille", label=label)
        plt.title(title)
        self.refresh()
