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

import math
from collections.abc import Mapping
from dataclasses import replace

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
#: Axis → ACRO's full-stick rate (deg/s), expo and super-expo parameters.
_ACRO = {
    "roll": ("MC_ACRO_R_MAX", "MC_ACRO_EXPO", "MC_ACRO_SUPEXPO"),
    "pitch": ("MC_ACRO_P_MAX", "MC_ACRO_EXPO", "MC_ACRO_SUPEXPO"),
    "yaw": ("MC_ACRO_Y_MAX", "MC_ACRO_EXPO_Y", "MC_ACRO_SUPEXPOY"),
}
#: SDLOG_PROFILE bits: 0 the default set (in a SITL build with EKF2's states and
#: innovations at the filter's rate: about 230 kB/s of its SIH quad's flight), 1 estimator
#: replay, 3 system identification (sensor_combined, vehicle_angular_velocity,
#: vehicle_torque_setpoint, vehicle_acceleration, actuator_motors at full rate), 4 high
#: rate (the same, with vehicle_rates_setpoint, vehicle_attitude(_setpoint),
#: vehicle_thrust_setpoint and manual_control_setpoint).
SDLOG_DEFAULT = 1 << 0
SDLOG_REPLAY = 1 << 1
SDLOG_SYSTEM_ID = 1 << 3
SDLOG_HIGH_RATE = 1 << 4
#: What a campaign's flight logs: every topic of its datasets (u, y, the rate and angle
#: set-points) at the loop rate, without the default set and the replay.
CAMPAIGN_LOG_PROFILE = SDLOG_SYSTEM_ID | SDLOG_HIGH_RATE
#: Beginning of PX4's STATUSTEXTs that name a failing pre-arm check.
PREFLIGHT_FAIL = "Preflight Fail"


class PX4(Px4Log):
    key = "px4"
    name = "PX4"
    default_mission = "px4_quadx.toml"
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
    # Its logger goes on writing for a moment after disarming (the process loads it
    # measures before it closes the file), and LOG_ENTRY numbers the files in the order
    # of its directory scan.
    log_settle_s = 1.0
    log_ids_chronological = False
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
    # "Preflight Fail: Yaw estimate error", and the generic "Arming denied: Resolve system
    # health failures first" of a reflight moments after a landing); arming is tried again
    # meanwhile, up to the ready timeout, and a refusal that lasts is raised with its text.
    transient_arm_refusals = ("velocity unstable", "estimate error", "health failures")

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

    def flight_failsafe(
        self, params: Mapping[str, float], path: str
    ) -> tuple[dict[str, float], str]:
        # Its settings are all in flight_params (the campaign adds them with the
        # vehicle's speed): nothing beyond them.
        return {}, (
            "AUTO.LAND when the sticks (MANUAL_CONTROL) stop for COM_RC_LOSS_T or the "
            "heartbeats for COM_DL_LOSS_T, from every mode"
        )

    # -- campaigns: flown with the sticks from the ground -----------------------------------

    # It arms and climbs in POSCTL, which holds height and position by itself between
    # manoeuvres, and lands in AUTO.LAND (which disarms it on the ground).
    takeoff_mode = "POSCTL"
    position_mode = "POSCTL"
    land_mode = "AUTO.LAND"
    # No multicopter System ID mode: every manoeuvre is flown with the sticks, the rate
    # ones in ACRO (body-rate sticks, the throttle stick is the thrust).
    systemid_from = ()
    pilot_rate_mode = "ACRO"
    verify_path = "pilot"
    verify_rate_hz = 250.0
    # Held in ACRO, a step tilts the vehicle on: short, POSCTL levels it after. Yaw tilts
    # nothing and rises slower: with PX4's autotuned yaw gains a 1 s step had not reached
    # 90 % in three flights.
    verify_step_s = {"roll": 0.6, "pitch": 0.6, "yaw": 1.5}
    # The yaw design's overshoot held as ArduCopter's: on its SITL the fastest yaw pair
    # verified 21.7 % and a rise of 77 ms against PX4's own autotune's 10.5 % and 625 ms.
    # Roll and pitch are not held: held to 10 %, no pair of the grid kept it on roll and
    # the one chosen instead (λ = −5.6 ± 5.7j) flew 69 % and 113 ms where the fastest flew
    # 59 % and 66 ms: the PID's zeros, not the dominant pair, make their overshoot.
    design_overshoot_max = {"yaw": 10.0}
    # The overshoot (%) a pole pair may promise as the verification measures it with the
    # gyro's noise fed back (the grey box flown with the noise the campaign's log carries:
    # :class:`~hexagcs.autopilots.px4.plant.NoisyVerification`), which replaces the clean
    # bound above. SIH's noise alone lifts a step's peak read through the verification's
    # low-pass by 5-15 points over the loop's own, the more the faster the design (its
    # cut-off is higher): the fastest roll and pitch pairs with the margin were predicted
    # 34-38 % and flew 31-46 %; PX4's own gains flew 15-30 %. Held to 32 %, roll flew
    # 30-31 % and pitch 23-33 % and tracked no better than PX4's gains (0.85-1.07 times
    # their RMS). Yaw is held alike: every pair of the grid is predicted 19-24 % there.
    noisy_overshoot_max = {"roll": 32.0, "pitch": 32.0, "yaw": 32.0}
    # The overshoot (%) the gains refined around the chosen pair keep, predicted so
    # (:meth:`~hexagcs.autopilots.px4.plant.NoisyVerification.refine`): most of the pair's
    # was its integrator's (on the recorded roll 23 % without the noise for KI 6.3 times
    # KP, where the refined gains, KI a quarter of it and KP 1.5 times, are predicted at
    # 15 % with the noise and track a tenth better). Roll and pitch are held to PX4's own
    # gains' (17-30 % flown); yaw, whose clean grey box predicted the fastest pair's 19 %
    # and which flew 11-26 % (its overshoot is the PID's, not the allocator's: PX4's gains
    # are predicted at 2-9 % and flew 4-11 %), to 10 %.
    refined_overshoot_max = {"roll": 20.0, "pitch": 20.0, "yaw": 10.0}

    def grey_box(self, est, val, params: Mapping[str, float], axis: str, rate_hz: float):
        """PX4's rate plant: the gyro low-pass, SIH's motor lag and damping from the
        parameters, gain and delay fitted to the excitation-instrument response
        (:mod:`hexagcs.autopilots.px4.plant`), with the scorer of the design's candidates
        that flies them with the gyro noise the record carries
        (:func:`~hexagcs.autopilots.px4.plant.noisy_design_axis`)."""
        from hexagcs.autopilots.px4.plant import noisy_design_axis

        if axis not in ("roll", "pitch", "yaw"):
            return None
        bound = self.noisy_overshoot_max.get(axis, math.inf)
        refined = self.refined_overshoot_max.get(axis)
        return noisy_design_axis(est, val, params, axis, rate_hz, self, bound, refined)

    def campaign_params(self, params: Mapping[str, float], mission) -> dict[str, float]:
        """SDLOG_PROFILE :data:`CAMPAIGN_LOG_PROFILE` for the flight; the mission's own
        value wins.

        PX4 reads SDLOG_PROFILE when its logger starts (at boot; measured on its SITL:
        set over MAVLink, the next flight's ULog still held the booted profile's topics):
        on a vehicle booted with another profile the value is recorded but the log is
        that profile's. See docs/px4.md.
        """
        chosen = mission is not None and "SDLOG_PROFILE" in getattr(mission, "params", {})
        if chosen or "SDLOG_PROFILE" not in params:
            return {}
        now = int(params["SDLOG_PROFILE"])
        wanted = CAMPAIGN_LOG_PROFILE
        return {} if wanted == now else {"SDLOG_PROFILE": float(wanted)}

    def angle_max_deg(self, params: Mapping[str, float]) -> float:
        return float(params.get("MPC_MAN_TILT_MAX", 35.0))

    def yaw_rate_max_dps(self, params: Mapping[str, float]) -> float:
        return float(params.get("MPC_MAN_Y_MAX", 150.0))

    def rate_stick(self, axis: str, rate_dps: float, params: Mapping[str, float]) -> float:
        """ACRO's stick for a body rate: the inverse of rate = MAX·superexpo(x, e, g)
        (``MC_ACRO_R_MAX``/``P_MAX``/``Y_MAX``, ``MC_ACRO_EXPO``/``_EXPO_Y``,
        ``MC_ACRO_SUPEXPO``/``SUPEXPOY``), by bisection: the curve rises monotonically.
        The sticks' sign is the rate's (MANUAL_CONTROL's x, nose down, is turned by
        :class:`hexagcs.rc.Sticks`)."""
        names = _ACRO[axis]
        full = float(params.get(names[0], 100.0))
        e = float(params.get(names[1], 0.0))
        g = float(params.get(names[2], 0.0))
        want = min(abs(rate_dps) / full, 1.0) if full > 0 else 0.0
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if superexpo(mid, e, g) < want:
                lo = mid
            else:
                hi = mid
        return math.copysign(0.5 * (lo + hi), rate_dps) if want > 0 else 0.0

    def logged_loop(self, loop, logged_hz: list[float]):
        """Its rate controller runs once per vehicle_angular_velocity, at the gyro's rate
        capped by IMU_GYRO_RATEMAX: the gyro's own rate is in no parameter (its SITL's SIH
        publishes at 250 Hz with IMU_GYRO_RATEMAX 800), so the rate the ULog holds the
        torque set-point at is the loop's."""
        rates = [hz for hz in logged_hz if hz > 0]
        if not rates:
            return loop
        return replace(loop, rate_hz=min(min(rates), loop.rate_hz))

    def controller_settings(self, params: Mapping[str, float], axis: str) -> dict[str, float]:
        names = self.rate_gain_names(axis)
        wanted = {"imax": names.imax, "ff": names.ff, "dgyro_cutoff_hz": "IMU_DGYRO_CUTOFF"}
        return {k: float(params[n]) for k, n in wanted.items() if n in params}

    def envelope_advice(self, points) -> dict | None:
        from hexagcs.autopilots.px4.envelope import px4_advice

        return px4_advice(points["points"])

    def angle_gain_names(self, axis: str) -> dict[str, str]:
        # MC_ROLL_P, MC_PITCH_P, MC_YAW_P: the attitude controller's gains (1/s).
        return {"p": f"MC_{axis.upper()}_P"}

    def rate_limit_param(self, axis: str) -> str:
        # MC_ROLLRATE_MAX and the like (deg/s): the rate the attitude loop may ask for.
        return f"{_RATE_NAMES[axis][0]}_MAX"

    # MC_ROLL_P and MC_PITCH_P range to 12 (6.5 by default), MC_YAW_P to 5 (2.8).
    angle_p_range = (0.5, 12.0)
    pilot_angle_mode = "STABILIZED"

    def angle_loop_form(self, params: Mapping[str, float], axis: str, rate_hz: float):
        form = super().angle_loop_form(params, axis, rate_hz)
        return replace(form, p_max=5.0) if form is not None and axis == "yaw" else form

    def rate_gain_names(self, axis: str) -> RateGainNames:
        prefix, int_lim = _RATE_NAMES[axis]
        return RateGainNames(
            p=f"{prefix}_P",
            i=f"{prefix}_I",
            d=f"{prefix}_D",
            imax=int_lim,
            ff=f"{prefix}_FF",
            k=f"{prefix}_K",
        )


def superexpo(x: float, e: float, g: float) -> float:
    """PX4's stick curve (``math::superexpo``) for 0 ≤ x ≤ 1: the expo
    (1 − e)·x + e·x³ stretched by (1 − g)/(1 − x·g), e in [0, 1], g in [0, 0.99]."""
    x = min(max(x, 0.0), 1.0)
    e = min(max(e, 0.0), 1.0)
    g = min(max(g, 0.0), 0.99)
    return ((1.0 - e) * x + e * x**3) * (1.0 - g) / (1.0 - x * g)
