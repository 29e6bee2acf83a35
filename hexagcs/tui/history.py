"""Recent attitude and set-point samples for the live plots.

Fed from message callbacks (cheap appends at the telemetry rate, up to 50 Hz per
message type); the plots read it at their own, slower refresh rate. Times are vehicle
seconds (``time_boot_ms``), so a SITL running faster than real time still shows a
proper time axis.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

# The telemetry's own quaternion conversion, so plots and the status line agree.
from hexagcs.link.telemetry import euler_from_quaternion

#: Samples kept per series: 20 s at 50 Hz, more than any plot window shows.
MAXLEN = 1000

#: Series names: measured angles and rates, then their set-points.
MEASURED = ("roll", "pitch", "yaw", "p", "q", "r")
TARGET = ("roll_sp", "pitch_sp", "yaw_sp", "p_sp", "q_sp", "r_sp")
#: (axis, quantity) → (measured series, set-point series).
PAIRS = {
    ("roll", "angle"): ("roll", "roll_sp"),
    ("pitch", "angle"): ("pitch", "pitch_sp"),
    ("yaw", "angle"): ("yaw", "yaw_sp"),
    ("roll", "rate"): ("p", "p_sp"),
    ("pitch", "rate"): ("q", "q_sp"),
    ("yaw", "rate"): ("r", "r_sp"),
}


class AttitudeHistory:
    """Time series of attitude (ATTITUDE) and set-points (ATTITUDE_TARGET), degrees.

    Parameters
    ----------
    maxlen : int
        Samples kept per series.
    """

    def __init__(self, maxlen: int = MAXLEN) -> None:
        self.t: dict[str, deque[float]] = {}
        self.v: dict[str, deque[float]] = {}
        for name in MEASURED + TARGET:
            self.t[name] = deque(maxlen=maxlen)
            self.v[name] = deque(maxlen=maxlen)
        self.latest_t = 0.0
        self.samples = 0  # messages taken, for tests and the refresh logic

    def _add(self, names: tuple[str, ...], t: float, values: tuple[float, ...]) -> None:
        if self.t[names[0]] and t < self.t[names[0]][-1] - 1.0:
            self.clear()  # the vehicle restarted: its clock went back
        for name, value in zip(names, values, strict=True):
            self.t[name].append(t)
            self.v[name].append(math.degrees(value))
        self.latest_t = max(self.latest_t, t)
        self.samples += 1

    def on_message(self, m: Any) -> None:
        """Subscription callback for ATTITUDE and ATTITUDE_TARGET."""
        kind = m.get_type()
        t = m.time_boot_ms / 1000.0
        if kind == "ATTITUDE":
            self._add(
                MEASURED,
                t,
                (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed),
            )
        elif kind == "ATTITUDE_TARGET":
            roll, pitch, yaw = euler_from_quaternion(list(m.q))
            self._add(
                TARGET,
                t,
                (roll, pitch, yaw, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate),
            )

    def clear(self) -> None:
        """Forget every sample."""
        for d in (*self.t.values(), *self.v.values()):
            d.clear()
        self.latest_t = 0.0

    def window(self, name: str, seconds: float) -> tuple[list[float], list[float]]:
        """Samples of ``name`` in the last ``seconds``: times relative to now (≤ 0), values."""
        ts, vs = self.t[name], self.v[name]
        start = self.latest_t - seconds
        # Walk back from the newest sample: the window is short against the buffer.
        n = 0
        for t in reversed(ts):
            if t < start:
                break
            n += 1
        if n == 0:
            return [], []
        times = [t - self.latest_t for t in list(ts)[-n:]]
        return times, list(vs)[-n:]
