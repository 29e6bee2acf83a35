"""Streamed telemetry: what is sent, how often, built from the vehicle's state.

Each peer has its own :class:`Streams` (message id → interval), changed by
SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM like ArduPilot's per-port ``SRx_`` rates.
Intervals run on simulation time, so a stream at 10 Hz delivers ten messages per
simulated second at any ``--speedup``; a message is sent at most once per control
period, which caps every rate at ``SCHED_LOOP_HZ``. :class:`Builder` turns the vehicle's
state into messages, building each message at most once per control period however
many peers want it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

from sitl.link.mav import mavlink
from sitl.link.peers import Counters

M = mavlink

#: Default rates (Hz) of a new peer, close to what ArduCopter streams to a ground station
#: that asks for its usual rates. 0 = off until requested.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_ACTUATOR_CONTROL_TARGET: 10.0,
    M.MAVLINK_MSG_ID_SCALED_IMU: 5.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 5.0,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 5.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 0.0,
}

#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM), following ArduPilot's assignment.
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_SCALED_IMU,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,),
    M.MAV_DATA_STREAM_RC_CHANNELS: (
        M.MAVLINK_MSG_ID_RC_CHANNELS,
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    ),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,),
    M.MAV_DATA_STREAM_EXTRA1: (
        M.MAVLINK_MSG_ID_ATTITUDE,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
        M.MAVLINK_MSG_ID_ACTUATOR_CONTROL_TARGET,
    ),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME,),
}

#: Messages sent when asked for with MAV_CMD_REQUEST_MESSAGE but never streamed.
ON_REQUEST_ONLY = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)

VIRTUAL_CONTROL_NAMES = ("UP", "UQ", "UR", "UW")

GRAVITY = 9.80665
STATUSTEXT_LEN = 50


def hz_to_interval_us(hz: float) -> int:
    """Interval in µs of a rate in Hz (0 = off)."""
    return 0 if hz <= 0 else max(1, round(1e6 / hz))


class Streams:
    """Per-peer stream intervals, scheduled on simulation time.

    Parameters
    ----------
    now_us : int
        Simulation time at which the peer appeared; every stream is due then.
    """

    def __init__(self, now_us: int) -> None:
        self.interval_us: dict[int, int] = {
            k: hz_to_interval_us(v) for k, v in DEFAULT_RATES_HZ.items()
        }
        self.next_us: dict[int, int] = dict.fromkeys(self.interval_us, now_us)

    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> bool:
        """Apply MAV_CMD_SET_MESSAGE_INTERVAL; False when ``msg_id`` is not streamable.

        ``interval_us`` -1 stops the stream, 0 restores its default rate.
        """
        if msg_id not in self.interval_us or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            self.interval_us[msg_id] = 0
        elif interval_us == 0:
            self.interval_us[msg_id] = hz_to_interval_us(DEFAULT_RATES_HZ[msg_id])
        else:
            self.interval_us[msg_id] = max(1, int(interval_us))
        self.next_us[msg_id] = now_us
        return True

    def set_group(self, stream_id: int, rate_hz: float, start: bool, now_us: int) -> bool:
        """Apply REQUEST_DATA_STREAM; MAV_DATA_STREAM_ALL (0) sets every group."""
        if stream_id == M.MAV_DATA_STREAM_ALL:
            ids = [i for group in STREAM_GROUPS.values() for i in group]
        elif stream_id in STREAM_GROUPS:
            ids = list(STREAM_GROUPS[stream_id])
        else:
            return False
        interval = hz_to_interval_us(rate_hz) if start else 0
        for i in ids:
            self.interval_us[i] = interval
            self.next_us[i] = now_us
        return True

    def due(self, now_us: int) -> list[int]:
        """Message ids due at ``now_us``; advances their schedule."""
        out = []
        for msg_id, interval in self.interval_us.items():
            if interval and now_us >= self.next_us[msg_id]:
                out.append(msg_id)
                nxt = self.next_us[msg_id] + interval
                # After a pause (or an interval shorter than the control period) do not
                # burst to catch up: at most one message per control period.
                self.next_us[msg_id] = nxt if nxt > now_us - interval else now_us + interval
        return out


def _clip(x: float, lo: float, hi: float) -> float:
    if not math.isfinite(x):
        return 0.0
    return lo if x < lo else hi if x > hi else x


def _int(x: float, lo: int, hi: int) -> int:
    """Round a float for an integer field, clamped to the field's range (NaN → lo)."""
    if not math.isfinite(x):
        return lo
    return int(min(max(round(x), lo), hi))


def _quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def _f(x: Any) -> float:
    return float(x) if x is not None else 0.0


class Builder:
    """Builds telemetry messages from a vehicle, once per control period.

    Parameters
    ----------
    vehicle : sitl.vehicle.Vehicle
        The vehicle whose state is reported.
    counters : Counters
        Link counters reported in SYS_STATUS.
    """

    def __init__(self, vehicle: Any, counters: Counters) -> None:
        self.v = vehicle
        self.counters = counters
        self._cache: dict[int, list] = {}
        self._cache_time = -1
        self._builders: dict[int, Callable[[Any], list]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target,
            M.MAVLINK_MSG_ID_ACTUATOR_CONTROL_TARGET: self._actuator_control_target,
            M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self._named_values,
            M.MAVLINK_MSG_ID_SCALED_IMU: self._scaled_imu,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self._highres_imu,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self._rc_channels,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo_output,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }

    def can_build(self, msg_id: int) -> bool:
        """True for the message ids MAV_CMD_REQUEST_MESSAGE can ask for."""
        return msg_id in self._builders

    def build(self, msg_id: int) -> list:
        """The messages for ``msg_id`` at the vehicle's current time (cached per period)."""
        now = self.v.time_us
        if now != self._cache_time:
            self._cache.clear()
            self._cache_time = now
        msgs = self._cache.get(msg_id)
        if msgs is None:
            try:
                msgs = self._builders[msg_id](self.v.state)
            except Exception:
                # A state value that cannot be encoded must not stop the other streams.
                self.counters.handler_errors += 1
                msgs = []
            self._cache[msg_id] = msgs
        return msgs

    # -- one method per message ------------------------------------------------------

    def heartbeat(self) -> Any:
        """The HEARTBEAT message (also sent outside the stream schedule)."""
        return self._heartbeat(None)[0]

    def _heartbeat(self, st: Any) -> list:
        v = self.v
        base = (
            M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
        if getattr(v, "failsafe", False):
            status = M.MAV_STATE_CRITICAL
        return [
            M.MAVLink_heartbeat_message(
                int(v.mav_type), M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(v.mode), status, 3
            )
        ]

    def _sys_status(self, st: Any) -> list:
        c = self.counters
        sensors = (
            M.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_3D_MAG
            | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | M.MAV_SYS_STATUS_SENSOR_BATTERY
        )

        def u16(n: int) -> int:
            return min(int(n), 0xFFFF)

        return [
            M.MAVLink_sys_status_message(
                sensors,
                sensors,
                sensors,
                0,
                _int(_f(st.battery_v) * 1000.0, 0, 0xFFFF),
                -1,
                -1,
                0,
                u16(c.rejected),
                u16(c.bad_frames),
                u16(c.sig_rejected),
                u16(c.bad_values),
                u16(c.unknown_ids),
            )
        ]

    def _system_time(self, st: Any) -> list:
        return [M.MAVLink_system_time_message(int(time.time() * 1e6), self._boot_ms())]

    def _boot_ms(self) -> int:
        return int(self.v.time_us // 1000) & 0xFFFFFFFF

    def _attitude(self, st: Any) -> list:
        return [
            M.MAVLink_attitude_message(
                self._boot_ms(),
                _f(st.roll),
                _f(st.pitch),
                _f(st.yaw),
                _f(st.p),
                _f(st.q),
                _f(st.r),
            )
        ]

    def _attitude_target(self, st: Any) -> list:
        q = _quat(_f(st.roll_des), _f(st.pitch_des), _f(st.yaw))
        return [
            M.MAVLink_attitude_target_message(
                self._boot_ms(),
                0,
                q,
                _f(st.p_des),
                _f(st.q_des),
                _f(st.r_des),
                _clip(_f(st.uw) / 100.0, 0.0, 1.0),
            )
        ]

    def _virtual(self, st: Any) -> list[float]:
        return [_f(st.up), _f(st.uq), _f(st.ur), _f(st.uw)]

    def _actuator_control_target(self, st: Any) -> list:
        controls = [_clip(u / 100.0, -1.0, 1.0) for u in self._virtual(st)] + [0.0] * 4
        return [M.MAVLink_actuator_control_target_message(int(self.v.time_us), 0, controls)]

    def _named_values(self, st: Any) -> list:
        ms = self._boot_ms()
        return [
            M.MAVLink_named_value_float_message(ms, name.encode(), value)
            for name, value in zip(VIRTUAL_CONTROL_NAMES, self._virtual(st), strict=True)
        ]

    def _scaled_imu(self, st: Any) -> list:
        acc = [_int(_f(a) / GRAVITY * 1000.0, -32768, 32767) for a in st.acc]
        gyr = [_int(_f(g) * 1000.0, -32768, 32767) for g in st.gyro]
        return [M.MAVLink_scaled_imu_message(self._boot_ms(), *acc, *gyr, 0, 0, 0, 4500)]

    def _highres_imu(self, st: Any) -> list:
        acc = [_f(a) for a in st.acc]
        gyr = [_f(g) for g in st.gyro]
        alt = _f(st.alt)
        pressure = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588 if alt < 40000 else 0.0
        return [
            M.MAVLink_highres_imu_message(
                int(self.v.time_us), *acc, *gyr, 0.0, 0.0, 0.0, pressure, 0.0, alt, 25.0, 0x1C3F
            )
        ]

    def _local_position(self, st: Any) -> list:
        return [
            M.MAVLink_local_position_ned_message(
                self._boot_ms(),
                _f(st.x),
                _f(st.y),
                _f(st.z),
                _f(st.vn),
                _f(st.ve),
                _f(st.vd),
            )
        ]

    def _vfr_hud(self, st: Any) -> list:
        speed = math.hypot(_f(st.vn), _f(st.ve))
        heading = _int(math.degrees(_f(st.yaw)) % 360.0, 0, 359)
        throttle = _int(_f(st.uw), 0, 100)
        return [
            M.MAVLink_vfr_hud_message(speed, speed, heading, throttle, _f(st.alt), _f(st.climb))
        ]

    def _rc_channels(self, st: Any) -> list:
        ch = [_int(_f(c), 0, 0xFFFF) for c in list(self.v.rc_channels)[:18]]
        count = sum(1 for c in ch if c)
        ch += [0] * (18 - len(ch))
        return [M.MAVLink_rc_channels_message(self._boot_ms(), count, *ch, 255)]

    def _servo_output(self, st: Any) -> list:
        pwm = [_int(_f(p), 0, 0xFFFF) for p in list(st.pwm)[:16]]
        pwm += [0] * (16 - len(pwm))
        return [M.MAVLink_servo_output_raw_message(int(self.v.time_us) & 0xFFFFFFFF, 0, *pwm)]

    def _autopilot_version(self, st: Any) -> list:
        caps = (
            M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_FTP
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        version = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 official
        return [
            M.MAVLink_autopilot_version_message(
                caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
            )
        ]


def statustext(severity: int, text: str, chunk_id: int) -> list:
    """STATUSTEXT messages for ``text``, split into 50-character chunks when longer."""
    data = text.encode("utf-8", errors="replace")
    if len(data) <= STATUSTEXT_LEN:
        return [M.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i : i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    return [
        M.MAVLink_statustext_message(severity, chunk, chunk_id, seq)
        for seq, chunk in enumerate(chunks[:256])
    ]


def send_due(builder: Builder, peers: Iterable[Any], now_us: int) -> None:
    """Send every stream message due at ``now_us`` to each peer."""
    for peer in peers:
        for msg_id in peer.streams.due(now_us):
            for msg in builder.build(msg_id):
                peer.send(msg)


def sev_name(severity: int) -> str:
    """Severity name for log lines, e.g. ``WARNING``."""
    entry = M.enums["MAV_SEVERITY"].get(severity)
    return entry.name.replace("MAV_SEVERITY_", "") if entry else str(severity)
