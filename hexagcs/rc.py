"""RC override: a stick model and a streamer of RC_CHANNELS_OVERRIDE or MANUAL_CONTROL.

:class:`Sticks` holds roll, pitch and yaw in −1…1, spring-centred (with ``spring_s``
they return to the centre that long after the last deflection, like a released stick)
and throttle in 0…1, which stays where it was put. They map to channels 1–4 as
ArduPilot's default RCMAP (roll, pitch, throttle, yaw): 1000–2000 µs, centre 1500.

:class:`Manual` (``vehicle.manual``) sends the sticks at a steady rate (50 Hz by
default) because the vehicle drops an override it has not heard for RC_OVERRIDE_TIME.
With ``vehicle_time=True`` the period is vehicle time (the telemetry's
``time_boot_ms``, extrapolated between reports), so a SITL at ``--speedup`` 20 still
sees 50 overrides per simulated second; the wall rate is capped by the event loop's
timer resolution (about 1 kHz). Stopping sends one override with the four channels 0,
which hands them back to the radio. A per-send callback scripts inputs.

An autopilot that takes no RC override (PX4) gets the same sticks as MANUAL_CONTROL
(``Manual.protocol = "manual_control"``, set from its profile): x pitch (forward, nose
down, positive), y roll, r yaw in −1000…1000 and z throttle in 0…1000. It has no
"release": when the stream stops, the vehicle's manual-control loss failsafe takes over
after its timeout (PX4: ``COM_RC_LOSS_T``, action ``NAV_RCL_ACT``).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from hexagcs.link.connection import MavConnection
from hexagcs.link.mav import UINT16_MAX, M
from hexagcs.link.telemetry import Telemetry

N_CHANNELS = 18
DEFAULT_MAP = (1, 2, 3, 4)  # channels of roll, pitch, throttle, yaw
PROTOCOLS = ("rc_override", "manual_control")


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass
class Sticks:
    """Pilot sticks.

    Parameters
    ----------
    roll, pitch, yaw : float
        −1…1; positive is right roll, nose up, yaw right (higher PWM).
    throttle : float
        0…1.
    spring_s : float, optional
        Seconds after the last :meth:`set` of an axis that it springs back to 0; None
        keeps every deflection until changed.
    channel_map : tuple of int
        Channels (1-based) of roll, pitch, throttle, yaw.
    """

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0
    spring_s: float | None = None
    channel_map: tuple[int, int, int, int] = DEFAULT_MAP
    _touched: dict[str, float] = field(default_factory=dict, repr=False)

    def set(
        self,
        roll: float | None = None,
        pitch: float | None = None,
        yaw: float | None = None,
        throttle: float | None = None,
    ) -> None:
        """Move the sticks given (others stay); values are clipped to their range."""
        now = time.monotonic()
        for name, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
            if v is not None:
                setattr(self, name, _clip(float(v), -1.0, 1.0))
                self._touched[name] = now
        if throttle is not None:
            self.throttle = _clip(float(throttle), 0.0, 1.0)

    def centre(self) -> None:
        """Let go of roll, pitch and yaw."""
        self.roll = self.pitch = self.yaw = 0.0

    def _spring(self, now: float) -> None:
        if self.spring_s is None:
            return
        for name in ("roll", "pitch", "yaw"):
            t = self._touched.get(name)
            if t is not None and now - t > self.spring_s:
                setattr(self, name, 0.0)
                del self._touched[name]

    def pwm(self) -> tuple[int, int, int, int]:
        """Roll, pitch, throttle, yaw in µs (after springing back what was let go)."""
        self._spring(time.monotonic())

        def centred(v: float) -> int:
            return int(round(1500 + 500 * _clip(v, -1.0, 1.0)))

        return (
            centred(self.roll),
            centred(self.pitch),
            int(round(1000 + 1000 * _clip(self.throttle, 0.0, 1.0))),
            centred(self.yaw),
        )

    def manual_control(self) -> tuple[int, int, int, int]:
        """MANUAL_CONTROL x, y, z, r: pitch forward (nose down) and roll right, throttle
        0…1000, yaw right (after springing back what was let go)."""
        self._spring(time.monotonic())
        return (
            int(round(-1000 * _clip(self.pitch, -1.0, 1.0))),
            int(round(1000 * _clip(self.roll, -1.0, 1.0))),
            int(round(1000 * _clip(self.throttle, 0.0, 1.0))),
            int(round(1000 * _clip(self.yaw, -1.0, 1.0))),
        )

    def channels(self) -> list[int]:
        """The 18 RC_CHANNELS_OVERRIDE fields: the four sticks, the rest "ignore"."""
        out = [UINT16_MAX] * N_CHANNELS
        for ch, v in zip(self.channel_map, self.pwm(), strict=True):
            out[ch - 1] = v
        return out


#: ``on_send(sticks, t)``: called before each send with the seconds since the streamer
#: started (vehicle seconds with ``vehicle_time``); may move the sticks.
OnSend = Callable[[Sticks, float], None]


class Manual:
    """RC override of one vehicle (``vehicle.manual``).

    Parameters
    ----------
    conn : MavConnection
        The link.
    telemetry : Telemetry
        Target ids and the vehicle clock.
    """

    def __init__(self, conn: MavConnection, telemetry: Telemetry) -> None:
        self.conn = conn
        self.tm = telemetry
        self.sticks = Sticks()
        self.sent = 0
        #: "rc_override" or "manual_control" (the autopilot's profile sets it).
        self.protocol = "rc_override"
        #: Called with the 18 values of every override sent (who watches for others').
        self.on_sent: Callable[[list[int]], None] | None = None
        self._task: asyncio.Task | None = None

    @property
    def running(self) -> bool:
        return self._task is not None and not self._task.done()

    def send_channels(self, channels: list[int]) -> None:
        """Send one RC_CHANNELS_OVERRIDE with these 18 values (0 release, 65535 ignore)."""
        chans = (list(channels) + [UINT16_MAX] * N_CHANNELS)[:N_CHANNELS]
        self.conn.send(
            M.MAVLink_rc_channels_override_message(
                self.tm.target_system, self.tm.target_component, *chans
            )
        )
        self.sent += 1
        if self.on_sent is not None:
            self.on_sent(chans)

    def send_manual_control(self, x: int, y: int, z: int, r: int) -> None:
        """Send one MANUAL_CONTROL with these axes (no buttons)."""
        self.conn.send(M.MAVLink_manual_control_message(self.tm.target_system, x, y, z, r, 0))
        self.sent += 1

    def send_once(self) -> None:
        """Send the sticks now."""
        if self.protocol == "manual_control":
            self.send_manual_control(*self.sticks.manual_control())
        else:
            self.send_channels(self.sticks.channels())

    def release(self) -> None:
        """Give the stick channels back to the radio (0 on each); MANUAL_CONTROL has no
        such message: its stream just ends."""
        if self.protocol == "manual_control":
            return
        chans = [UINT16_MAX] * N_CHANNELS
        for ch in self.sticks.channel_map:
            chans[ch - 1] = 0
        self.send_channels(chans)

    def start(
        self,
        rate_hz: float = 50.0,
        vehicle_time: bool = False,
        on_send: OnSend | None = None,
    ) -> None:
        """Start streaming the sticks (replacing a running streamer)."""
        if self._task is not None:
            self._task.cancel()
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        self._task = asyncio.get_running_loop().create_task(
            self._run(1.0 / rate_hz, vehicle_time, on_send)
        )

    async def stop(self, release: bool = True) -> None:
        """Stop streaming; with ``release`` hand the channels back (0)."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            if release:
                self.release()

    def _step(self, t: float, on_send: OnSend | None) -> None:
        if on_send is not None:
            on_send(self.sticks, t)
        self.send_once()

    async def _run(self, period: float, vehicle_time: bool, on_send: OnSend | None) -> None:
        clock = self.tm.clock
        if not vehicle_time:
            t0 = time.monotonic()
            k = 0
            while True:
                self._step(time.monotonic() - t0, on_send)
                k += 1
                due = t0 + k * period
                now = time.monotonic()
                if due < now - period:  # fell behind (a busy loop): do not burst
                    t0, k = now, 0
                    due = now + period
                await asyncio.sleep(max(due - now, 0.0))
        period_ms = period * 1000.0
        while clock.last_ms is None:  # no vehicle time yet: nothing to measure it by
            await asyncio.sleep(0.01)
        start = clock.now_ms()
        due_ms = start
        while True:
            now_ms = clock.now_ms()
            if now_ms >= due_ms:
                self._step((now_ms - start) / 1000.0, on_send)
                due_ms += period_ms
                if due_ms < now_ms - period_ms:
                    due_ms = now_ms + period_ms
            wait = (due_ms - now_ms) / 1000.0 / max(clock.speed, 1e-3)
            # Until the vehicle's speed is known, look often rather than oversleep.
            longest = 0.05 if clock.measured >= 0.1 else 0.002
            await asyncio.sleep(_clip(wait, 0.0005, longest))
