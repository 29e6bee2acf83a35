"""The PX4 profile: what PX4 does differently from hexa-sitl and ArduCopter.

- HEARTBEAT ``autopilot`` 12 (MAV_AUTOPILOT_PX4); modes in ``custom_mode`` as main mode
  and sub-mode (:mod:`.modes`), selected by DO_SET_MODE's param2 and param3.
- Integer parameters (INT32) travel bytewise in PARAM_VALUE/PARAM_SET's float field, and
  there is no ``@PARAM/param.pck``: the list comes by PARAM_REQUEST_LIST.
- It streams its telemetry unasked on a ground-station link, seven messages at 50 Hz;
  hexagcs sets the rates of what it reads, stops two it does not, and asks for what is
  missing (SYSTEM_TIME, a clock before the estimator runs; HIGHRES_IMU).
- It takes no RC_CHANNELS_OVERRIDE: a ground station's sticks are MANUAL_CONTROL
  (x pitch, y roll, r yaw ±1000, z throttle 0…1000). It arms without a transmitter with
  MANUAL_CONTROL streaming, the throttle at mid stick in ALTCTL/POSCTL (it refuses above
  60 %) and low in MANUAL/STABILIZED/ACRO.
- Its failsafes while a ground station flies it: :mod:`.failsafe`.
- Pre-arm checks: SYS_STATUS's pre-arm bit; "Preflight Fail: …" STATUSTEXTs say what fails.
- Rate controllers (``mc_rate_control``): torque = K·(P·e + I·∫e − D·dω/dt) + FF·ω_sp, output
  ±1, integrator limit ``MC_*R_INT_LIM``; parameters ``MC_ROLLRATE_*``, ``MC_PITCHRATE_*``,
  ``MC_YAWRATE_*``.
- Logs are ULog files, listed by LOG_REQUEST_LIST and read over MAVFTP
  (``/log/<date>/<time>.ulg``); LOG_REQUEST_DATA (a new one replaces the one being
  served) stays available with ``method="log"``.
"""

from __future__ import annotations

from collections.abc import Mapping

from hexagcs.autopilots.base import SENSOR_BITS, Identity, RateGainNames, ReadyState
from hexagcs.autopilots.px4 import failsafe
from hexagcs.autopilots.px4 import modes as px4_modes
from hexagcs.autopilots.px4.log import Px4Log
from hexagcs.link.mav import M

#: Axis → (rate-parameter prefix, integrator-limit parameter).
_RATE_NAMES = {
    "roll": ("MC_ROLLRATE", "MC_RR_INT_LIM"),
    "pitch": ("MC_PITCHRATE", "MC_PR_INT_LIM"),
    "yaw": ("MC_YAWRATE", "MC_YR_INT_LIM"),
}
#: Beginning of PX4's STATUSTEXTs that name a failing pre-arm check.
PREFLIGHT_FAIL = "Preflight Fail"


class PX4(Px4Log):
    key = "px4"
    name = "PX4"
    modes = px4_modes.MODES
    marker_params = ("SYS_AUTOSTART", "COM_RC_IN_MODE", "MC_ROLLRATE_P")
    param_encoding = "bytewise"
    params_over_ftp = False
    manual_protocol = "manual_control"
    rate_output_unit = "1"
    rate_output_limit = 1.0
    hover_throttle_param = "MPC_THR_HOVER"
    manual_throttle_modes = px4_modes.MANUAL_THROTTLE_MODES
    # Its MAVFTP serves about 0.85 MB/s at real time (22 packets per pass of its MAVLink
    # loop); LOG_REQUEST_DATA asked for in ranges it sends in about a pass came down at
    # 1.4 MB/s (median; asked to the end, its bursts overflowed a loaded ground station's
    # socket and it managed 0.3). A log transfer that stalls is finished over MAVFTP.
    log_method = "log"
    log_ftp_layout = "dated"
    log_suffix = ".ulg"
    log_requests_queued = False
    # A request to the end is answered with up to 256 kB per pass of its MAVLink loop.
    log_request_chunk = 128 * 1024
    # Its ground-station link sends seven messages at 50 Hz unasked (ATTITUDE and its
    # quaternion, targets, positions, outputs): in a SITL ten times faster than real time,
    # 3500 frames a wall second, under which answers to parameter reads were lost. Asked
    # down to what hexagcs reads (about 70 frames a second of vehicle time), the two it
    # does not read stopped, and SYSTEM_TIME (a clock before the estimator runs) and
    # HIGHRES_IMU added.
    stream_rates_hz = {
        M.MAVLINK_MSG_ID_ATTITUDE: 25.0,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 5.0,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 2.0,
        M.MAVLINK_MSG_ID_HIGHRES_IMU: 5.0,
    }

    @classmethod
    def matches(cls, identity: Identity) -> bool:
        return identity.autopilot == M.MAV_AUTOPILOT_PX4 and super().matches(identity)

    def mode_command(self, custom_mode: int) -> tuple[float, ...]:
        return px4_modes.set_mode_params(custom_mode)

    def arming_throttle(self, mode: str) -> float:
        # ALTCTL/POSCTL (and the AUTO modes, whose sticks override them) refuse
        # "throttle above centre" beyond 60 %; the manual-thrust modes want it low.
        return 0.0 if mode in px4_modes.MANUAL_THROTTLE_MODES else 0.5

    # Estimator checks that fail for a while after boot or a landing and pass by
    # themselves (measured on its SITL: "Preflight Fail: horizontal velocity unstable",
    # "Preflight Fail: Yaw estimate error"); arming is tried again meanwhile.
    transient_arm_refusals = ("velocity unstable", "estimate error")

    def ready_state(self, telemetry) -> ReadyState:
        """SYS_STATUS's pre-arm bit where PX4 reports it; PX4 v1.15 does not mark it
        present, and then the vehicle is ready when every enabled sensor is healthy (the
        arming command's refusal says the rest, "Preflight Fail: …")."""
        status = telemetry.sys_status
        if status is None:
            return ReadyState(False, ("no SYS_STATUS yet",))
        if status.present & M.MAV_SYS_STATUS_PREARM_CHECK:
            state = super().ready_state(telemetry)
        else:
            bad = [
                f"{name} unhealthy"
                for name, b in SENSOR_BITS.items()
                if status.enabled & b and not status.health & b
            ]
            state = ReadyState(not bad, tuple(bad))
        if state.ready:
            return state
        texts = [
            t.text for t in list(telemetry.messages)[-20:] if t.text.startswith(PREFLIGHT_FAIL)
        ]
        return ReadyState(False, tuple(dict.fromkeys((*state.problems, *texts))))

    def flight_params(self, params: Mapping[str, float], speed: float = 1.0) -> dict[str, float]:
        return failsafe.flight_params(params, speed)

    def rate_gain_names(self, axis: str) -> RateGainNames:
        prefix, int_lim = _RATE_NAMES[axis]
        return RateGainNames(
            p=f"{prefix}_P",
            i=f"{prefix}_I",
            d=f"{prefix}_D",
            imax=int_lim,
            ff=f"{prefix}_FF",
        )
