"""The vehicle's state as its telemetry reports it, kept current from the messages.

:class:`Telemetry` subscribes to a :class:`~hexagcs.link.connection.MavConnection` and
updates plain attributes (mode, armed, attitude, desired rates, RC channels, servo
outputs, virtual controls, position, altitude, vehicle time, STATUSTEXT messages, link
quality). Read them at any time; :meth:`Telemetry.wait_for` waits for a condition on
them. ``altitude`` is the height above home (GLOBAL_POSITION_INT's relative altitude
when the vehicle sends it, VFR_HUD's otherwise). Angles are radians and rates rad/s as on the wire; the virtual controls
Up, Uq, Ur, Uw are in percent (−100…100) like the vehicle's mixer inputs.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from hexagcs.link.connection import LinkStats, MavConnection
from hexagcs.link.mav import COPTER_MODES, M, text_field

STATUSTEXT_KEEP = 200
#: Longest extrapolation of the vehicle clock past its last report (wall seconds): when
#: telemetry stops, the vehicle may have stopped too.
CLOCK_HOLD_S = 0.25
#: Wall time over which the vehicle clock's speed (vehicle s per wall s) is measured.
CLOCK_WINDOW_S = 0.5
#: ... and in vehicle time: at most this many report intervals, and never less than
#: CLOCK_AHEAD_MIN_MS. A SITL at --speedup max that the CPU starves stops between two
#: reports while its measured speed still says hundreds of vehicle seconds per wall
#: second; unbounded, a few wall milliseconds would be extrapolated into seconds.
CLOCK_AHEAD_INTERVALS = 3.0
CLOCK_AHEAD_MIN_MS = 100.0
#: A wait given in the vehicle's own time lasts at most this many times its length (plus
#: PATIENCE_CEILING_S) of wall time: a vehicle whose clock stands still has stopped.
PATIENCE_CEILING_FACTOR = 10.0
PATIENCE_CEILING_S = 5.0


@dataclass
class Attitude:
    """Estimated attitude (rad) and body rates (rad/s)."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    time_boot_ms: int = 0


@dataclass
class AttitudeTarget:
    """What the controller wants: attitude (rad), body rates (rad/s), thrust 0…1."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    thrust: float = 0.0
    time_boot_ms: int = 0


@dataclass
class VirtualControls:
    """Controller outputs before the mixer, percent: roll, pitch, yaw moment, thrust."""

    up: float = 0.0
    uq: float = 0.0
    ur: float = 0.0
    uw: float = 0.0


@dataclass
class Position:
    """Local position (m, north-east-down) and velocity (m/s)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    time_boot_ms: int = 0


@dataclass(frozen=True)
class SysStatus:
    """The sensor bit fields (MAV_SYS_STATUS_SENSOR) of the last SYS_STATUS."""

    present: int = 0
    enabled: int = 0
    health: int = 0


class StatusText(NamedTuple):
    """One STATUSTEXT (chunks joined)."""

    seq: int  # counts every text received, from 1
    wall_time: float  # time.time() when it arrived
    time_boot_ms: int  # vehicle time estimate when it arrived
    severity: int
    text: str

    @property
    def severity_name(self) -> str:
        e = M.enums["MAV_SEVERITY"].get(self.severity)
        return e.name.removeprefix("MAV_SEVERITY_") if e else str(self.severity)


@dataclass
class LinkQuality:
    """How well the vehicle is heard."""

    heartbeat_age: float  # wall seconds since its last HEARTBEAT (inf before the first)
    received: int
    lost: int
    loss_percent: float
    bad: int
    sent: int


def euler_from_quaternion(q: list[float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX) of the unit quaternion ``q`` = (w, x, y, z)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class VehicleClock:
    """The vehicle's ``time_boot_ms`` between reports, extrapolated at its own speed.

    A SITL at ``--speedup`` N runs N vehicle seconds per wall second; the speed is
    measured from successive reports so callers can schedule in vehicle time.
    """

    def __init__(self) -> None:
        self.last_ms: int | None = None
        self._last_wall = 0.0
        self._samples: deque[tuple[float, int]] = deque()
        self.speed = 1.0  # vehicle seconds per wall second
        self.measured = 0.0  # wall seconds the speed was measured over (0: a guess)
        self.interval_ms = 0.0  # mean vehicle time between reports
        self._out = 0.0

    def update(self, ms: int, wall: float | None = None, now: bool = True) -> None:
        """Record a report of ``time_boot_ms`` = ``ms``.

        ``now`` False: the stamp is that of the data the message carries, not of its
        sending (PX4's ATTITUDE_TARGET keeps the attitude set-point's time, which stands
        still in ACRO: seconds old). Such a stamp moves the clock forward only; an older
        one is not taken for a vehicle that restarted.
        """
        wall = time.monotonic() if wall is None else wall
        if self.last_ms is not None and ms < self.last_ms - 1000 and now:
            # The vehicle restarted: start over.
            self._samples.clear()
            self._out = 0.0
        elif self.last_ms is not None and ms < self.last_ms:
            return  # a late packet from before the last report, or a data stamp
        self.last_ms = ms
        self._last_wall = wall
        self._samples.append((wall, ms))
        while len(self._samples) > 2 and wall - self._samples[1][0] >= CLOCK_WINDOW_S:
            self._samples.popleft()
        w0, m0 = self._samples[0]
        if wall - w0 >= 0.01 and ms > m0:
            self.speed = (ms - m0) / 1000.0 / (wall - w0)
            self.measured = wall - w0
        if len(self._samples) > 1:
            self.interval_ms = (ms - m0) / (len(self._samples) - 1)

    @property
    def last_wall(self) -> float:
        """``time.monotonic()`` of the last report."""
        return self._last_wall

    def now_ms(self, wall: float | None = None) -> float:
        """Estimated vehicle time (ms) now; never goes backwards; 0 before any report."""
        if self.last_ms is None:
            return 0.0
        wall = time.monotonic() if wall is None else wall
        ahead = min(max(wall - self._last_wall, 0.0), CLOCK_HOLD_S)
        limit = max(CLOCK_AHEAD_MIN_MS, CLOCK_AHEAD_INTERVALS * self.interval_ms)
        est = self.last_ms + min(self.speed * ahead * 1000.0, limit)
        if est < self._out and self._out - est < 1000.0:
            return self._out
        self._out = est
        return est


_TIMED = frozenset(
    {
        "ATTITUDE",
        "ATTITUDE_TARGET",
        "SYSTEM_TIME",
        "LOCAL_POSITION_NED",
        "SCALED_IMU",
        "RC_CHANNELS",
        "NAMED_VALUE_FLOAT",
    }
)
#: Of those, the messages whose ``time_boot_ms`` may be the time of the data they carry
#: rather than of their sending (PX4: the set-point's and the estimate's): they move the
#: clock forward only (:meth:`VehicleClock.update`). Measured on PX4's SITL in ACRO at 5x:
#: ATTITUDE_TARGET stamped with the moment ACRO began, seconds back; each one was taken for
#: a restart, the clock's speed was then measured over a jump of seconds (hundreds of
#: vehicle seconds per wall second), the stick stream ran ahead of the vehicle and waited
#: for it: 83 MANUAL_CONTROL in a 6 s chirp instead of 300, pauses of up to 0.7 s.
_DATA_STAMPED = frozenset({"ATTITUDE_TARGET", "LOCAL_POSITION_NED"})


@dataclass
class Telemetry:
    """The vehicle's latest reported state; see the module docstring."""

    conn: MavConnection
    target_system: int = 1
    target_component: int = 1
    custom_mode: int | None = None
    base_mode: int = 0
    system_status: int = 0
    mav_type: int = 0
    autopilot: int = 0
    attitude: Attitude = field(default_factory=Attitude)
    attitude_target: AttitudeTarget = field(default_factory=AttitudeTarget)
    virtual: VirtualControls = field(default_factory=VirtualControls)
    position: Position = field(default_factory=Position)
    rc_channels: list[int] = field(default_factory=lambda: [0] * 18)
    servo_outputs: list[int] = field(default_factory=lambda: [0] * 16)
    altitude: float = 0.0
    #: MAV_LANDED_STATE from EXTENDED_SYS_STATE (1 on the ground, 2 in the air, 3 taking off,
    #: 4 landing); None until the vehicle sends one. The autopilot's own land detector:
    #: the altitude estimate drifts by decimetres over a flight, this does not.
    landed_state: int | None = None
    climb: float = 0.0
    throttle: int = 0
    battery_voltage: float | None = None
    sys_status: SysStatus | None = None
    #: Flight mode name → number of the autopilot (its profile sets it on connecting).
    modes: dict[str, int] = field(default_factory=lambda: dict(COPTER_MODES))
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s² (SCALED_IMU / HIGHRES_IMU)
    gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s
    messages: deque[StatusText] = field(default_factory=lambda: deque(maxlen=STATUSTEXT_KEEP))
    clock: VehicleClock = field(default_factory=VehicleClock)
    last_heartbeat: float = -math.inf  # time.monotonic()
    last_heartbeat_ms: float | None = None  # vehicle time estimate when it came
    seen: set[str] = field(default_factory=set)  # message types received so far
    _text_seq: int = 0
    _relative_alt: bool = False  # altitude comes from GLOBAL_POSITION_INT.relative_alt
    _chunks: dict[int, list[bytes]] = field(default_factory=dict)
    _waiters: list[tuple[Callable[[Telemetry], bool], asyncio.Future]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._heartbeat,
            "ATTITUDE": self._attitude,
            "ATTITUDE_TARGET": self._attitude_target,
            "ACTUATOR_CONTROL_TARGET": self._actuator,
            "NAMED_VALUE_FLOAT": self._named_value,
            "LOCAL_POSITION_NED": self._position,
            "VFR_HUD": self._vfr_hud,
            "GLOBAL_POSITION_INT": self._global_position,
            "RC_CHANNELS": self._rc,
            "SERVO_OUTPUT_RAW": self._servo,
            "SYS_STATUS": self._sys_status,
            "EXTENDED_SYS_STATE": self._extended_sys_state,
            "SCALED_IMU": self._scaled_imu,
            "HIGHRES_IMU": self._highres_imu,
            "STATUSTEXT": self._statustext,
        }
        self._sub = self.conn.subscribe(self._on_message)

    # -- derived values --------------------------------------------------------------

    @property
    def armed(self) -> bool:
        """True when the last HEARTBEAT had the safety-armed flag."""
        return bool(self.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode_name(self) -> str:
        """Flight mode name (the autopilot's numbering), "" before the first HEARTBEAT."""
        if self.custom_mode is None:
            return ""
        return self.mode_label(self.custom_mode)

    def mode_label(self, number: int) -> str:
        """Name of mode ``number`` (the number when unknown)."""
        for name, n in self.modes.items():
            if n == number:
                return name
        return str(number)

    def prearm_texts(self, last: int = 20) -> list[str]:
        """The vehicle's latest distinct "PreArm: …" STATUSTEXTs (ArduPilot's way of
        saying which pre-arm check fails), oldest first."""
        texts = [t.text for t in list(self.messages)[-last:] if t.text.startswith("PreArm")]
        return list(dict.fromkeys(texts))

    @property
    def time_boot_ms(self) -> int:
        """Last vehicle time reported (ms since the vehicle started; 0 before any)."""
        return self.clock.last_ms or 0

    def vehicle_time_s(self) -> float:
        """Vehicle time now (s), extrapolated between reports at the vehicle's speed."""
        return self.clock.now_ms() / 1000.0

    @property
    def heartbeat_age(self) -> float:
        """Wall seconds since the vehicle's last HEARTBEAT."""
        return time.monotonic() - self.last_heartbeat

    def heartbeat_missing(self, seconds: float) -> bool:
        """True when no HEARTBEAT came for ``seconds`` of wall time and of the vehicle's
        own time (it sends one a second of its time), as :meth:`patience` waits.

        A vehicle that says nothing at all for ``seconds``, or whose clock is unknown,
        misses it after ``seconds`` of wall time; one whose telemetry runs on slower
        than real time after ``seconds`` of its time, at most
        ``PATIENCE_CEILING_FACTOR * seconds + PATIENCE_CEILING_S`` of wall time.
        """
        now = time.monotonic()
        age = now - self.last_heartbeat
        if age <= seconds:
            return False
        if age >= PATIENCE_CEILING_FACTOR * seconds + PATIENCE_CEILING_S:
            return True
        clock = self.clock
        if clock.last_ms is None or self.last_heartbeat_ms is None:
            return True
        if now - clock.last_wall >= seconds:
            return True  # silent: a link gone, not a slow vehicle
        return clock.now_ms() - self.last_heartbeat_ms >= seconds * 1000.0

    @property
    def link(self) -> LinkQuality:
        """Link quality: heartbeat age and packet counts from sequence numbers."""
        s: LinkStats = self.conn.stats
        return LinkQuality(self.heartbeat_age, s.received, s.lost, s.loss_percent, s.bad, s.sent)

    def texts_since(self, seq: int) -> list[StatusText]:
        """STATUSTEXTs received after the one numbered ``seq``."""
        return [t for t in self.messages if t.seq > seq]

    @property
    def text_seq(self) -> int:
        """Number of the last STATUSTEXT received (0 before any)."""
        return self._text_seq

    # -- waiting ---------------------------------------------------------------------

    async def wait_for(self, predicate: Callable[[Telemetry], bool], timeout: float) -> None:
        """Return as soon as ``predicate(telemetry)`` is true (checked on every message).

        Raises
        ------
        TimeoutError
            When it is still false after ``timeout`` seconds.
        """
        if predicate(self):
            return
        fut = asyncio.get_running_loop().create_future()
        entry = (predicate, fut)
        self._waiters.append(entry)
        try:
            await asyncio.wait_for(fut, timeout)
        finally:
            if entry in self._waiters:
                self._waiters.remove(entry)

    def patience(self, seconds: float) -> Callable[[], bool]:
        """A test that turns true once ``seconds`` have passed in wall time and in the
        vehicle's own time (wall time alone before any vehicle time report).

        A vehicle slower than real time (a SITL on a loaded machine, or one whose
        telemetry the ground station reads late) gets its own time to do a thing; one
        whose clock stands still has had its time after the wall-clock ceiling,
        ``PATIENCE_CEILING_FACTOR * seconds + PATIENCE_CEILING_S``, and one that has
        said nothing for ``seconds`` of wall time is not waited for beyond them.
        """
        now = time.monotonic()
        wall_end = now + seconds
        ceiling = now + PATIENCE_CEILING_FACTOR * seconds + PATIENCE_CEILING_S
        clock = self.clock
        vehicle_end = None if clock.last_ms is None else clock.now_ms() + seconds * 1000.0

        def waited() -> bool:
            wall = time.monotonic()
            if wall >= ceiling:
                return True
            if wall < wall_end:
                return False
            silent = wall - clock.last_wall >= seconds
            return vehicle_end is None or silent or clock.now_ms() >= vehicle_end

        return waited

    async def sleep(
        self, seconds: float, vehicle_time: bool = True, timeout: float | None = None
    ) -> None:
        """Wait ``seconds`` of vehicle time (wall time without vehicle time reports).

        Raises
        ------
        TimeoutError
            When vehicle time has not advanced that far after ``timeout`` wall seconds
            (default ``10 * seconds + 5``): the vehicle stopped or runs very slowly.
        """
        if not vehicle_time or self.clock.last_ms is None:
            await asyncio.sleep(seconds)
            return
        target = self.clock.now_ms() + seconds * 1000.0
        limit = 10.0 * seconds + 5.0 if timeout is None else timeout
        await self.wait_for(lambda t: t.clock.now_ms() >= target, limit)

    # -- updates ---------------------------------------------------------------------

    def close(self) -> None:
        """Stop following the connection."""
        self._sub.cancel()

    def _on_message(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target_system:
            return
        t = msg.get_type()
        self.seen.add(t)
        if t in _TIMED:
            self.clock.update(int(msg.time_boot_ms), now=t not in _DATA_STAMPED)
        handler = self._handlers.get(t)
        if handler is not None:
            handler(msg)
        if self._waiters:
            for pred, fut in list(self._waiters):
                if fut.done():
                    continue
                try:
                    ok = pred(self)
                except Exception as exc:
                    fut.set_exception(exc)
                    continue
                if ok:
                    fut.set_result(None)

    def _heartbeat(self, m: Any) -> None:
        if m.get_srcComponent() != self.target_component or m.type == M.MAV_TYPE_GCS:
            return
        self.custom_mode = int(m.custom_mode)
        self.base_mode = int(m.base_mode)
        self.system_status = int(m.system_status)
        self.mav_type = int(m.type)
        self.autopilot = int(m.autopilot)
        self.last_heartbeat = time.monotonic()
        self.last_heartbeat_ms = self.clock.now_ms() if self.clock.last_ms is not None else None

    def _attitude(self, m: Any) -> None:
        self.attitude = Attitude(
            m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed, m.time_boot_ms
        )

    def _attitude_target(self, m: Any) -> None:
        roll, pitch, yaw = euler_from_quaternion(list(m.q))
        self.attitude_target = AttitudeTarget(
            roll,
            pitch,
            yaw,
            m.body_roll_rate,
            m.body_pitch_rate,
            m.body_yaw_rate,
            m.thrust,
            m.time_boot_ms,
        )

    def _actuator(self, m: Any) -> None:
        if "NAMED_VALUE_FLOAT" in self.seen:
            return  # the named values are unclipped; prefer them when both come
        c = m.controls
        self.virtual = VirtualControls(c[0] * 100.0, c[1] * 100.0, c[2] * 100.0, c[3] * 100.0)

    def _named_value(self, m: Any) -> None:
        name = text_field(m.name).upper()
        if name in ("UP", "UQ", "UR", "UW"):
            setattr(self.virtual, name.lower(), float(m.value))

    def _position(self, m: Any) -> None:
        self.position = Position(m.x, m.y, m.z, m.vx, m.vy, m.vz, m.time_boot_ms)

    def _vfr_hud(self, m: Any) -> None:
        if not self._relative_alt:
            self.altitude = float(m.alt)
        self.climb = float(m.climb)
        self.throttle = int(m.throttle)

    def _global_position(self, m: Any) -> None:
        # VFR_HUD's alt is above mean sea level on ArduPilot; the height above home is
        # what take-off, hover and landing are judged by.
        self._relative_alt = True
        self.altitude = m.relative_alt / 1000.0

    def _rc(self, m: Any) -> None:
        self.rc_channels = [getattr(m, f"chan{i}_raw") for i in range(1, 19)]

    def _servo(self, m: Any) -> None:
        self.servo_outputs = [getattr(m, f"servo{i}_raw") for i in range(1, 17)]

    def _sys_status(self, m: Any) -> None:
        self.sys_status = SysStatus(
            int(m.onboard_control_sensors_present),
            int(m.onboard_control_sensors_enabled),
            int(m.onboard_control_sensors_health),
        )
        if m.voltage_battery not in (0, 0xFFFF):
            self.battery_voltage = m.voltage_battery / 1000.0

    def _extended_sys_state(self, m: Any) -> None:
        self.landed_state = int(m.landed_state) or None  # 0: the vehicle does not know

    def _scaled_imu(self, m: Any) -> None:
        g = 9.80665 / 1000.0
        self.acc = (m.xacc * g, m.yacc * g, m.zacc * g)
        self.gyro = (m.xgyro / 1000.0, m.ygyro / 1000.0, m.zgyro / 1000.0)

    def _highres_imu(self, m: Any) -> None:
        self.acc = (m.xacc, m.yacc, m.zacc)
        self.gyro = (m.xgyro, m.ygyro, m.zgyro)

    def _statustext(self, m: Any) -> None:
        raw = m.text if isinstance(m.text, bytes) else str(m.text).encode("utf-8", "replace")
        raw = raw.split(b"\0", 1)[0]
        ident = getattr(m, "id", 0) or 0
        if ident:
            # Long texts come in 50-byte chunks sharing an id; the last is shorter.
            parts = self._chunks.setdefault(ident, [])
            parts.append(raw)
            if len(raw) == 50 and len(parts) < 256:
                return
            raw = b"".join(self._chunks.pop(ident))
        self._text_seq += 1
        self.messages.append(
            StatusText(
                self._text_seq,
                time.time(),
                int(self.clock.now_ms()),
                int(m.severity),
                raw.decode("utf-8", "replace"),
            )
        )
