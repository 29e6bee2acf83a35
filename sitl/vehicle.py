"""The vehicle: simulation core plus the event-driven flight software around it.

:class:`Vehicle` adds to :class:`sitl.core.SimCore` what a real autopilot decides between
control periods: RC input and its timeouts, arming with pre-arm checks, mode changes,
failsafes, the onboard excitation schedule and the onboard DataFlash log. The MAVLink link
(:mod:`sitl.link`) and headless scenarios drive the same object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sitl.core import SimCore
from sitl.dataflash import LogStore
from sitl.fast import layout as L
from sitl.flight import excitation as exc
from sitl.flight.attitude import STEP_LIMITED, gain_step_refusal
from sitl.flight.modes import ALT_HOLD, LAND, LOITER, MODE_NAMES, STABILIZE, SYSTEMID
from sitl.flight.schedule import SCHEDULE_PARAMS, schedule_step_refusal
from sitl.logschema import LogWriter
from sitl.model.airframe import FRAME_ROTORS
from sitl.model.plant import HOVER_PARAMS, hover_failure
from sitl.params import ParamStore

#: Time constant (s) of the body rate the arming check's stillness is judged on.
STILL_TC_S = 0.2

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that skips the checks
MAV_TYPES = {4: 2, 6: 13, 8: 14}  # rotor count → MAV_TYPE (QUADROTOR, HEXAROTOR, OCTOROTOR)
FRAME_LABELS = {4: "quad", 6: "hexa", 8: "octa"}
N_RC = 18
SEV_EMERGENCY, SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 0, 2, 4, 5, 6
LAND_DISARM_S = 1.0
# ArduCopter's crash check: attitude error beyond 30° for 2 s while the acceleration
# (1 Hz low-pass) stays under 3 m/s²; here also within CRASH_ALT_M of the ground.
CRASH_ANGLE_RAD = math.radians(30.0)
CRASH_TIME_S = 2.0
CRASH_ACCEL_MAX = 3.0
CRASH_ACCEL_HZ = 1.0
CRASH_ALT_M = 1.0


@dataclass
class VehicleState:
    """Snapshot of the last control period, SI units (angles rad, rates rad/s)."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    roll_des: float = 0.0
    pitch_des: float = 0.0
    yawrate_des: float = 0.0
    p_des: float = 0.0
    q_des: float = 0.0
    r_des: float = 0.0
    up: float = 0.0
    uq: float = 0.0
    ur: float = 0.0
    uw: float = -100.0
    pwm: list[float] = field(default_factory=list)
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    alt: float = 0.0
    climb: float = 0.0
    alt_target: float = 0.0
    acc: tuple[float, float, float] = (0.0, 0.0, -9.81)
    gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
    on_ground: bool = True
    excitation: float = 0.0
    battery_v: float = 12.6
    thrust: float = 0.0
    true_roll: float = 0.0
    true_pitch: float = 0.0
    true_yaw: float = 0.0
    rotor_speed: list[float] = field(default_factory=list)

    @classmethod
    def from_record(cls, rec: np.ndarray, n: int, batt_v: float) -> VehicleState:
        t = L.R_TRUTH
        return cls(
            roll=rec[L.R_ROLL],
            pitch=rec[L.R_PITCH],
            yaw=rec[L.R_YAW],
            p=rec[L.R_P],
            q=rec[L.R_P + 1],
            r=rec[L.R_P + 2],
            roll_des=rec[L.R_ROLL_CMD],
            pitch_des=rec[L.R_PITCH_CMD],
            yawrate_des=rec[L.R_YAWRATE_CMD],
            p_des=rec[L.R_PDES],
            q_des=rec[L.R_PDES + 1],
            r_des=rec[L.R_PDES + 2],
            up=rec[L.R_UP],
            uq=rec[L.R_UQ],
            ur=rec[L.R_UR],
            uw=rec[L.R_UW],
            pwm=rec[L.R_PWM : L.R_PWM + n].tolist(),
            x=rec[t],
            y=rec[t + 1],
            z=rec[t + 2],
            vn=rec[t + 3],
            ve=rec[t + 4],
            vd=rec[t + 5],
            true_roll=rec[t + 6],
            true_pitch=rec[t + 7],
            true_yaw=rec[t + 8],
            alt=rec[L.R_ALT],
            climb=rec[L.R_CLIMB],
            alt_target=rec[L.R_ALT_TGT],
            acc=(rec[L.R_AX], rec[L.R_AX + 1], rec[L.R_AX + 2]),
            gyro=(rec[L.R_P], rec[L.R_P + 1], rec[L.R_P + 2]),
            on_ground=bool(rec[L.R_GROUND] > 0.5),
            excitation=rec[L.R_EXC],
            battery_v=batt_v,
            thrust=rec[L.R_THRUST],
            rotor_speed=rec[L.R_OMEGA : L.R_OMEGA + n].tolist(),
        )


def sticks_from_channels(ch: Sequence[int]) -> tuple[float, float, float, float]:
    """Roll, pitch, yaw in [−1, 1] and throttle in [0, 1] from channels 1–4 (µs).

    A channel nobody drives (0) reads as centred sticks and throttle low.
    """

    def centred(v: int) -> float:
        return 0.0 if v <= 0 else min(max((v - 1500) / 500.0, -1.0), 1.0)

    thr = 0.0 if ch[2] <= 0 else min(max((ch[2] - 1000) / 1000.0, 0.0), 1.0)
    return centred(ch[0]), centred(ch[1]), centred(ch[3]), thr


class Vehicle:
    """One simulated multirotor with its onboard flight software.

    Parameters
    ----------
    params : ParamStore, optional
        Live parameters; a fresh default set when omitted.
    seed : int
        Seed of all randomness (sensor noise, biases, excitation noise).
    state_dir : Path, optional
        Where logs are kept (``state_dir/logs``); no log without it.
    """

    def __init__(
        self, params: ParamStore | None = None, seed: int = 0, state_dir: Path | None = None
    ) -> None:
        self.params = params if params is not None else ParamStore()
        self.core = SimCore(self.params, seed=seed)
        self.seed = seed
        self.n_rotors = self.core.n_rotors
        self.frame_name = FRAME_LABELS[self.n_rotors]
        self.mav_type = MAV_TYPES[self.n_rotors]
        self.armed = False
        self.mode = STABILIZE
        self._mode_before_sysid = ALT_HOLD
        self.on_message: Callable[[int, str], None] | None = None
        self._rc_override = [0] * N_RC
        self._rc_override_time = -math.inf
        self._rc_seen = False
        self._rc_source: object = None  # link address of the override's sender
        self._rc_dropped = False  # a never-ending override outlived its ground station
        self._gcs_time = (-math.inf, -math.inf)  # (vehicle, wall) time of the last heartbeat
        self._gcs_seen = False
        # The body rate the arming check judges stillness on, averaged over STILL_TC_S.
        self._still_rate = 0.0
        self._gcs_heard: dict[object, tuple[float, float]] = {}  # the same by sender
        # The link sets a wall clock: heartbeats go out by the wall clock, so faster than
        # real time a link counts as lost only after FS_GCS_TIMEOUT of both clocks.
        self.wall_clock: Callable[[], float] | None = None
        self._landed_time = 0.0
        self._idle_time = 0.0
        self._fs_radio = False
        self._fs_gcs = False
        self._crash_time = 0.0
        self._crash_acc = 0.0  # filtered |specific force| − g, m/s²
        self._exc_signal: np.ndarray | None = None
        self._exc_axis = 0
        self._exc_index = 0
        self._exc_freq: np.ndarray | None = None
        self._ang_err = [0.0, 0.0]  # averaged roll and pitch command error (rad), SYSTEMID
        self._inputs = np.zeros((1, L.IN_SIZE))
        self.last_record = np.zeros(L.R_SIZE)
        self.state = VehicleState(pwm=[1000.0] * self.n_rotors, rotor_speed=[0.0] * self.n_rotors)
        self.log_store = LogStore(Path(state_dir) / "logs") if state_dir is not None else None
        self.log: LogWriter | None = None
        self.params.on_change(self._param_changed)
        self.params.add_veto(self._param_veto)
        if self.params.load_error:
            self._say(SEV_WARNING, self.params.load_error)
        if self.log_store is not None and self.params["LOG_DISARMED"]:
            self._open_log()

    # -- time ---------------------------------------------------------------------------
    @property
    def control_hz(self) -> float:
        return self.core.control_hz

    @property
    def time_s(self) -> float:
        return self.core.time_s

    @property
    def time_us(self) -> int:
        return self.core.time_us

    @property
    def boot_time_ms(self) -> int:
        return self.core.time_us // 1000

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def failsafe(self) -> str:
        """The failsafe in force: "radio", "gcs" or "" (none)."""
        return "radio" if self._fs_radio else "gcs" if self._fs_gcs else ""

    # -- messages -----------------------------------------------------------------------
    def _say(self, severity: int, text: str) -> None:
        if self.log is not None:
            self.log.message(self.time_us, text)
        if self.on_message is not None:
            self.on_message(severity, text)

    def _param_veto(self, name: str, value: float, candidate) -> str | None:
        """Refuse in-range values that would break the vehicle (see docs/sitl.md)."""
        if self.armed and name in STEP_LIMITED:
            why = gain_step_refusal(
                name, value, self.params.values, self.params.by_name[name].default
            )
            if why is not None:
                return why
        if self.armed and name in SCHEDULE_PARAMS:
            throttle = (self.last_record[L.R_UW] + 100.0) / 200.0
            why = schedule_step_refusal(name, value, self.params.values, candidate, throttle)
            if why is not None:
                return why
        if name in HOVER_PARAMS:
            why = hover_failure(candidate)
            if why is not None:
                return f"{name} {value:g} refused: {why}"
        return None

    def _param_changed(self, name: str, value: float) -> None:
        self.core.refresh()
        if (
            name.startswith("FRAME_")
            and FRAME_ROTORS[int(self.params["FRAME_CLASS"])] != self.n_rotors
        ):
            self._say(SEV_NOTICE, f"{name} takes effect after a restart")
        if self.log is not None:
            self.log.param(self.time_us, name, value)
            if name == "SIM_LOG_HOLE_END":
                # a time limit holds from when it is set, in the log already open too
                p = self.params
                self.log.holes(p["SIM_LOG_HOLE_MS"], p["SIM_LOG_HOLE_S"], value)

    # -- RC -----------------------------------------------------------------------------
    def set_rc_override(self, chans: Sequence[int], source: object = None) -> bool:
        """RC_CHANNELS_OVERRIDE: 0 releases a channel, 65535 leaves it as it is.

        ``source`` names the sender (the link passes its address; in-process callers
        leave it None). With ``RC_OVERRIDE_TIME`` < 0 an override from a sender whose
        heartbeat has been silent for ``FS_GCS_TIMEOUT`` is refused (returns False):
        an override that never times out must not outlive its ground station.
        """
        if source is not None:
            # A sender that never sent a heartbeat gets FS_GCS_TIMEOUT from its first
            # override, like one whose heartbeat stopped then.
            self._gcs_heard.setdefault(source, self._now())
            if self._never_times_out() and self._source_silent(source):
                return False
        for i, v in enumerate(list(chans)[:N_RC]):
            if v == 65535:
                continue
            self._rc_override[i] = int(v) if 800 <= v <= 2200 else 0
        self._rc_override_time = self.time_s
        self._rc_source = source
        self._rc_dropped = False
        self._rc_seen = self._rc_seen or any(self._rc_override[:4])
        return True

    def manual_control(self, x: float, y: float, z: float, r: float, source: object = None) -> bool:
        """MANUAL_CONTROL: x pitch, y roll, r yaw in −1000…1000; z throttle 0…1000."""

        def pwm(v: float) -> int:
            return int(round(1500 + 0.5 * min(max(v, -1000.0), 1000.0)))

        thr = int(round(1000 + min(max(z, 0.0), 1000.0)))
        return self.set_rc_override([pwm(y), pwm(x), thr, pwm(r)] + [65535] * (N_RC - 4), source)

    def _never_times_out(self) -> bool:
        return self.params["RC_OVERRIDE_TIME"] < 0

    def _now(self) -> tuple[float, float]:
        wall = self.wall_clock() if self.wall_clock is not None else math.inf
        return self.time_s, wall

    def _silent_since(self, heard: tuple[float, float]) -> bool:
        """True when ``heard`` is more than FS_GCS_TIMEOUT ago in vehicle and wall time."""
        timeout = self.params["FS_GCS_TIMEOUT"]
        sim, wall = self._now()
        wall_silent = self.wall_clock is None or wall - heard[1] > timeout
        return sim - heard[0] > timeout and wall_silent

    def _source_silent(self, source: object) -> bool:
        return self._silent_since(self._gcs_heard.get(source, (-math.inf, -math.inf)))

    def _rc_fresh(self) -> bool:
        if self._rc_dropped:
            return False
        timeout = self.params["RC_OVERRIDE_TIME"]
        return timeout < 0 or (self.time_s - self._rc_override_time) <= timeout

    def _drop_orphaned_override(self) -> None:
        """Release an override that never times out once its sender has gone silent."""
        src = self._rc_source
        if self._rc_dropped or src is None or not self._never_times_out():
            return
        if not any(self._rc_override) or not self._source_silent(src):
            return
        self._rc_override = [0] * N_RC
        self._rc_dropped = True
        self._say(
            SEV_CRITICAL,
            f"RC override dropped: no heartbeat from its ground station for "
            f"{self.params['FS_GCS_TIMEOUT']:g} s",
        )

    @property
    def rc_channels(self) -> list[int]:
        """The 16 channels the vehicle uses (µs; 0 where nothing drives a channel)."""
        return list(self._rc_override[:16]) if self._rc_fresh() else [0] * 16

    def gcs_heartbeat(self, source: object = None) -> None:
        """A heartbeat of the vehicle's ground station (the link filters by system id)."""
        self._gcs_time = self._now()
        self._gcs_seen = True
        self._gcs_heard[source] = self._gcs_time

    # -- arming -------------------------------------------------------------------------
    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm now, or None."""
        if self.mode not in (STABILIZE, ALT_HOLD, LOITER):
            return f"PreArm: mode {self.mode_name} not armable"
        _, _, _, thr = sticks_from_channels(self.rc_channels)
        if self.mode == STABILIZE and thr > 0.05:
            return "PreArm: throttle too high"
        if self.mode in (ALT_HOLD, LOITER) and thr > 0.5 + self.params["THR_DZ"]:
            return "PreArm: throttle too high"
        s = self.state
        if abs(s.roll) > math.radians(25) or abs(s.pitch) > math.radians(25):
            return "PreArm: leaning"
        if self._still_rate > math.radians(10):
            return "PreArm: gyros not still"
        if self.failsafe:
            return f"PreArm: {self.failsafe} failsafe"
        return None

    def arm(self, force: bool = False) -> str | None:
        """Arm; returns None on success, else the reason it was refused."""
        if self.armed:
            return None
        if not force and self.params["ARMING_CHECK"]:
            why = self.prearm_failure()
            if why:
                self._say(SEV_CRITICAL, why)
                return why
        self.armed = True
        self._idle_time = 0.0
        self._landed_time = 0.0
        if self.log_store is not None and self.params["LOG_BACKEND_TYPE"] and self.log is None:
            self._open_log()
        self._say(SEV_INFO, "Arming motors")
        return None

    def disarm(self, force: bool = False) -> str | None:
        """Disarm; refused in flight unless forced (as ArduPilot does)."""
        if not self.armed:
            return None
        if not force and not self.state.on_ground:
            return "Disarm refused: flying"
        self.armed = False
        if self.mode in (LAND, SYSTEMID):
            self._exc_signal = None
            self.mode = ALT_HOLD if self.mode == SYSTEMID else STABILIZE
        self._say(SEV_INFO, "Disarming motors")
        if self.log is not None and not self.params["LOG_DISARMED"]:
            self._close_log()
        return None

    # -- modes --------------------------------------------------------------------------
    def set_mode(self, num: int) -> str | None:
        """Change mode; returns None on success, else the reason."""
        num = int(num)
        if num not in MODE_NAMES:
            return f"unknown mode {num}"
        if num == self.mode:
            return None
        if num == SYSTEMID:
            return self.start_excitation()
        if self.mode == SYSTEMID:
            self._exc_signal = None
        self._enter(num)
        return None

    def _enter(self, num: int) -> None:
        self.mode = num
        if self.log is not None:
            self.log.mode(self.time_us, num)

    def start_excitation(self) -> str | None:
        """Enter SYSTEMID and run the excitation the SID_* parameters describe."""
        p = self.params
        axis = int(p["SID_AXIS"])
        if axis not in exc.VALID_AXES:
            return "SystemID: SID_AXIS not set"
        if not self.armed or self.state.on_ground:
            return "SystemID: must be flying"
        kind = int(p["SID_SIGNAL"])
        dur = exc.signal_duration(kind, p["SID_T_REC"], p["SID_DBL_T"])
        t = np.arange(int(math.ceil(dur * self.control_hz)) + 1) / self.control_hz
        noise = p["SID_NOISE"]
        sig = exc.generate(
            kind,
            t,
            p["SID_MAGNITUDE"],
            p["SID_F_START_HZ"],
            p["SID_F_STOP_HZ"],
            p["SID_T_REC"],
            p["SID_T_FADE_IN"],
            p["SID_T_FADE_OUT"],
            p["SID_DBL_T"],
            noise,
            self.core.rng_excitation,
        )
        if axis in exc.MIXER_AXES:
            self._exc_signal = sig  # percent
        else:
            self._exc_signal = np.radians(sig)  # deg or deg/s → rad or rad/s
        self._exc_freq = (
            exc.chirp_frequency(t, p["SID_F_START_HZ"], p["SID_F_STOP_HZ"], dur)
            if kind == exc.SIG_CHIRP
            else np.zeros_like(t)
        )
        self._exc_axis = axis
        self._exc_index = 0
        self._ang_err = [0.0, 0.0]
        if self.mode != SYSTEMID:
            keep = (ALT_HOLD, STABILIZE, LOITER)
            self._mode_before_sysid = self.mode if self.mode in keep else ALT_HOLD
        self._enter(SYSTEMID)
        self._say(SEV_INFO, f"SystemID: axis {axis}, {dur:.1f} s")
        return None

    def stop_excitation(self) -> None:
        """End the excitation early and return to the mode it was started from."""
        if self.mode == SYSTEMID:
            self._exc_signal = None
            self._enter(self._mode_before_sysid)
            self._say(SEV_INFO, "SystemID: stopped")

    # -- stepping -----------------------------------------------------------------------
    def _check_failsafes(self) -> None:
        """Raise and clear the radio and ground-station failsafes.

        As ArduCopter: a failsafe starts when its link is lost (LAND), ends when the link
        is back (the vehicle stays in LAND until the ground station picks a mode), and so
        a second loss in the same flight starts it again.
        """
        self._drop_orphaned_override()
        if not self.armed:
            self._fs_radio = self._fs_gcs = False
            return
        p = self.params
        radio_lost = bool(p["FS_THR_ENABLE"]) and self._rc_seen and not self._rc_fresh()
        self._fs_radio = self._failsafe_edge(self._fs_radio, radio_lost, "radio")
        gcs_lost = (
            bool(p["FS_GCS_ENABLE"]) and self._gcs_seen and self._silent_since(self._gcs_time)
        )
        self._fs_gcs = self._failsafe_edge(self._fs_gcs, gcs_lost, "GCS")

    def _failsafe_edge(self, active: bool, lost: bool, what: str) -> bool:
        """Start or end one failsafe; returns whether it is in force now."""
        if lost and not active:
            self._say(SEV_CRITICAL, f"Failsafe: {what} lost, landing")
            if self.mode != LAND:
                self._exc_signal = None
                self._enter(LAND)
            return True
        if active and not lost:
            self._say(SEV_WARNING, f"Failsafe: {what} back, failsafe cleared")
            return False
        return active

    def _next_excitation(self) -> float:
        if self._exc_signal is None or self.mode != SYSTEMID:
            return 0.0
        if self._exc_index >= len(self._exc_signal):
            self._exc_signal = None
            self._enter(self._mode_before_sysid)
            self._say(SEV_INFO, "SystemID: finished")
            return 0.0
        v = float(self._exc_signal[self._exc_index])
        self._exc_index += 1
        return v

    def step(self) -> None:
        """Advance one control period."""
        self._check_failsafes()
        row = self._inputs[0]
        roll, pitch, yaw, thr = sticks_from_channels(self.rc_channels)
        if self.failsafe and self.mode == LAND:
            roll = pitch = yaw = 0.0
        row[L.IN_ROLL], row[L.IN_PITCH], row[L.IN_YAW], row[L.IN_THR] = roll, pitch, yaw, thr
        # The excitation first: at its end it leaves SYSTEMID, and the period must then be
        # flown in the mode it returned to. Flown as SYSTEMID without its position hold, it
        # dropped the held position, and LOITER began holding wherever the sweep had
        # carried the vehicle (in wind, metres downwind of where it started).
        row[L.IN_EXC] = self._next_excitation()
        row[L.IN_MODE] = self.mode
        row[L.IN_ARMED] = 1.0 if self.armed else 0.0
        row[L.IN_EXC_AXIS] = self._exc_axis if self.mode == SYSTEMID else 0
        sysid_hold = self.mode == SYSTEMID and self.params["SID_POSHOLD"]
        row[L.IN_POSHOLD] = self.params["SID_POS_SCALE"] if sysid_hold else 0.0
        rate_only = self.mode == SYSTEMID and self._exc_axis in (7, 8)
        row[L.IN_RATE_ONLY] = 1.0 if rate_only and self.params["SID_RATE_ONLY"] else 0.0
        t_us = self.time_us
        rec = self.core.run(self._inputs)
        self.last_record = rec[0]
        self.state = VehicleState.from_record(rec[0], self.n_rotors, self.params["SIM_BATT_V"])
        self._average_rate()
        if self.log is not None:
            freq = 0.0
            if self._exc_freq is not None and self.mode == SYSTEMID and self._exc_index > 0:
                freq = float(self._exc_freq[min(self._exc_index - 1, len(self._exc_freq) - 1)])
            self.log.append(
                t_us,
                rec[0],
                self.rc_channels,
                freq,
                int(row[L.IN_EXC_AXIS]),
                self.core.imu_samples,
            )
        self._guard_excitation(rec[0], bool(row[L.IN_RATE_ONLY]))
        self._check_crash(bool(row[L.IN_RATE_ONLY]))
        self._after_step()

    def _guard_excitation(self, rec: np.ndarray, rate_only: bool) -> None:
        """Stop the excitation when the mean attitude is lost (SID_ANG_ERR).

        The error between commanded and measured roll and pitch, averaged over about a
        second, stays near zero while the loop follows a sweep, however fast; it grows
        when the rate loop sits at its output limit and the attitude wanders off.
        """
        limit = math.radians(self.params["SID_ANG_ERR"])
        if self.mode != SYSTEMID or self._exc_signal is None or limit <= 0.0 or rate_only:
            return
        k = (1.0 / self.control_hz) / exc.ANG_ERR_TAU_S
        for i, (cmd, meas) in enumerate(((L.R_ROLL_CMD, L.R_ROLL), (L.R_PITCH_CMD, L.R_PITCH))):
            self._ang_err[i] += k * ((rec[cmd] - rec[meas]) - self._ang_err[i])
        worst = max(range(2), key=lambda i: abs(self._ang_err[i]))
        if abs(self._ang_err[worst]) > limit:
            axis = ("roll", "pitch")[worst]
            self._exc_signal = None
            self._enter(self._mode_before_sysid)
            self._say(
                SEV_WARNING,
                f"SystemID: stopped, {axis} {math.degrees(abs(self._ang_err[worst])):.0f} deg "
                f"from its command (SID_ANG_ERR {self.params['SID_ANG_ERR']:g})",
            )

    def _check_crash(self, rate_only: bool) -> None:
        """Disarm a vehicle that lies on the ground far from its commanded attitude.

        ArduCopter's crash check (FS_CRASH_CHECK): attitude error beyond 30° for 2 s
        while the vehicle is not accelerating. Here it must also be within CRASH_ALT_M of
        the ground, so a vehicle still flying, however badly, is not dropped from the sky
        (an upset in the air recovers or falls and is then disarmed); a rate-only
        excitation, whose angle loop is open, is skipped as ArduCopter skips ACRO.
        """
        s = self.state
        ts = 1.0 / self.control_hz
        # |specific force| − g: zero at rest whatever the attitude, and unlike the
        # earth-frame acceleration it needs no attitude estimate (which a tumble spoils).
        acc = abs(math.hypot(*s.acc) - self.core.plant.gravity)
        k = 1.0 - math.exp(-2.0 * math.pi * CRASH_ACCEL_HZ * ts)
        self._crash_acc += k * (acc - self._crash_acc)
        if not self.armed or not self.params["FS_CRASH_CHECK"] or rate_only:
            self._crash_time = 0.0
            return

        def wrapped(a: float) -> float:
            return abs(math.remainder(a, 2.0 * math.pi))

        err = max(wrapped(s.roll_des - s.roll), wrapped(s.pitch_des - s.pitch))
        still = self._crash_acc < CRASH_ACCEL_MAX
        low = s.on_ground or s.alt < CRASH_ALT_M
        if err <= CRASH_ANGLE_RAD or not still or not low:
            self._crash_time = 0.0
            return
        self._crash_time += ts
        if self._crash_time >= CRASH_TIME_S:
            self._say(
                SEV_EMERGENCY,
                f"Crash: disarming, attitude error {math.degrees(err):.0f} deg > "
                f"{math.degrees(CRASH_ANGLE_RAD):.0f} for {CRASH_TIME_S:g} s",
            )
            self._crash_time = 0.0
            self.disarm(force=True)

    def _average_rate(self) -> None:
        """Average the largest body rate over :data:`STILL_TC_S` for the arming check: one
        sample of a noisy gyro (SIM_GYR_RND 0.15 rad/s) over 10°/s refused an arm that a
        vehicle at rest on the ground should get."""
        s = self.state
        alpha = min(1.0, 1.0 / (self.control_hz * STILL_TC_S))
        self._still_rate += alpha * (max(abs(s.p), abs(s.q), abs(s.r)) - self._still_rate)

    def _after_step(self) -> None:
        if not self.armed:
            return
        ts = 1.0 / self.control_hz
        on_ground = self.state.on_ground
        if self.mode == LAND and on_ground:
            self._landed_time += ts
            if self._landed_time >= LAND_DISARM_S:
                self._say(SEV_INFO, "Land complete")
                self.disarm(force=True)
                self._enter(STABILIZE if self.failsafe == "" else self.mode)
                return
        else:
            self._landed_time = 0.0
        delay = self.params["DISARM_DELAY"]
        if delay > 0 and on_ground and self.state.uw <= -0.9 * self.params["THR_ULIM"]:
            self._idle_time += ts
            if self._idle_time >= delay:
                self._say(SEV_INFO, "Auto disarm: landed at idle")
                self.disarm(force=True)
        else:
            self._idle_time = 0.0

    # -- log ------------------------------------------------------------------------------
    def _open_log(self) -> None:
        assert self.log_store is not None
        writer = self.log_store.start_log(time_us=self.time_us)
        p = self.params
        self.log = LogWriter(
            writer,
            self.n_rotors,
            int(p["LOG_RATE_DIV"]),
            hole_ms=p["SIM_LOG_HOLE_MS"],
            hole_period_s=p["SIM_LOG_HOLE_S"],
            hole_until_s=p["SIM_LOG_HOLE_END"],
            raw_opt=int(p["INS_RAW_LOG_OPT"]),
            nsub=self.core.nsub,
            imu_hz=self.core.imu_rate_hz,
        )
        self.log.header(self.time_us, dict(self.params.values), self.frame_name, self.mode)

    def _close_log(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None

    def flush_log(self) -> None:
        if self.log is not None:
            self.log.flush()

    def close(self) -> None:
        """Close the log (fsync) — call on shutdown."""
        self._close_log()
