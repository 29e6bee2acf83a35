"""ArduCopter (ArduPilot's multicopter firmware), on a real vehicle or in its SITL.

What it does differently from hexa-sitl, as its documentation and code say:

- It sends no telemetry streams until asked (REQUEST_DATA_STREAM or
  SET_MESSAGE_INTERVAL; its ``SRn_*`` rates start at 0).
- It arms only with the throttle stick at the bottom, after its pre-arm checks pass
  (SYS_STATUS's pre-arm bit; "PreArm: …" STATUSTEXTs say what fails).
- RC channel 5 (and up) are its flight-mode switch and auxiliary functions: a ground
  station overrides the four stick channels of RCMAP_* only and sends 65535 elsewhere.
- Its System ID mode (25) flies an exponential chirp only, entered in flight from a
  manual-throttle mode (STABILIZE or ACRO): the pilot's throttle still flies the vehicle
  while it runs, and it stays in the mode when done. ``SID_AXIS`` 1–3 add to the roll,
  pitch angle and yaw rate input, 7–9 to the body rate targets, 10–13 to the mixer;
  ``SID_MAGNITUDE`` is deg, deg/s or a fraction of full output (0–1); ``SID_T_REC`` is at
  most 255 s; the other ``SID_*`` parameters appear only once ``SID_AXIS`` is non-zero.
- Its rate controllers (AC_PID) act on the rate error in rad/s with output normalised
  to ±1, FF, target/error/derivative filters in Hz (``_FLTT``, ``_FLTE``, ``_FLTD``) and
  IMAX, at ``SCHED_LOOP_RATE``.
- ``ANGLE_MAX`` is in centidegrees; its logs hold RATE, PIDR/P/Y, SIDS/SIDD at the loop
  rate only with LOG_BITMASK's fast-attitude bit.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hexagcs.autopilots.arducopter.signals import ARDUCOPTER_SIGNALS, SID_AXES
from hexagcs.autopilots.base import (
    AXIS_CODES,
    LogSignals,
    LoopModel,
    Profile,
    RateGainNames,
)
from hexagcs.autopilots.filtermodel import FilterModel
from hexagcs.link.mav import M

#: Seconds SYSTEMID waits after it is entered before the chirp starts.
SYSTEMID_DELAY_S = 1.0
#: LOG_BITMASK bits: ATTITUDE_FAST (ATT, RATE, PIDs and SIDD every loop with MEDIUM),
#: ATTITUDE_MEDIUM, PID.
LOG_ATTITUDE_FAST = 1 << 0
LOG_ATTITUDE_MED = 1 << 1
LOG_PID = 1 << 12
LOG_CTUN = 1 << 4
#: The batch sampler as a campaign logs the gyro fast: the first IMU, pre- and post-filter
#: batches (INS_LOG_BAT_OPT bit 2) of INS_LOG_BAT_CNT (1024) samples, posted at its default
#: pace (32 samples every INS_LOG_BAT_LGIN 20 ms: a pre- and a post-filter batch every 4 s
#: or so). AP_InertialSensor allocates the sampler at boot: switched on, it needs a reboot.
BATCH_SAMPLER_PARAMS = {"INS_LOG_BAT_MASK": 1.0, "INS_LOG_BAT_OPT": 4.0}
#: Campaign settings that take effect only at boot ("PreArm: Batch sampling requires
#: reboot" until then).
BOOT_PARAMS = ("INS_LOG_BAT_MASK", "INS_LOG_BAT_CNT")
#: FS_GCS_ENABLE: land (1 is RTL, which needs a position and flies home first).
FS_GCS_LAND = 5.0
#: FS_OPTIONS bit "continue if in a pilot-controlled mode on GCS failsafe" (ArduCopter's
#: default sets it: STABILIZE, ACRO, ALT_HOLD, LOITER and SYSTEMID then ignore the lost
#: ground station while their throttle falls to the radio's).
FS_OPTION_GCS_CONTINUE_PILOT = 1 << 4
#: Longest FS_GCS_TIMEOUT (s) a campaign flies with: in SYSTEMID and ACRO the vehicle
#: holds the last throttle stick until the failsafe lands it, and does not hold its height.
FS_GCS_TIMEOUT_MAX = 5.0
#: Dead zone (PWM µs) of the throttle channel when RCn_DZ is not known.
THROTTLE_DZ_DEFAULT = 30.0


def pilot_throttle(stick_in: float, hover: float) -> float:
    """Throttle (0…1) of ArduCopter's manual-throttle modes for normalised stick input
    ``stick_in`` (0…1, mid stick 0.5): a cubic expo that puts ``hover`` at mid stick."""
    expo = min(max(-(hover - 0.5) / 0.375, -0.5), 1.0)
    return stick_in * (1.0 - expo) + expo * stick_in**3


def stick_input_for(throttle: float, hover: float) -> float:
    """The inverse of :func:`pilot_throttle` (bisection; the cubic rises monotonically)."""
    lo, hi = 0.0, 1.0
    target = min(max(throttle, 0.0), 1.0)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if pilot_throttle(mid, hover) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class ArduCopter(Profile):
    key = "arducopter"
    name = "ArduCopter"
    marker_params = ("FORMAT_VERSION", "SCHED_LOOP_RATE", "MOT_THST_HOVER")
    sid_axes = SID_AXES
    sid_signals: Mapping[str, int] = {}
    sid_noise = False
    sid_output_per_percent = 0.01
    sid_record_max_s = 255.0
    rate_output_unit = "1"
    loop_rate_param = "SCHED_LOOP_RATE"
    hover_throttle_param = "MOT_THST_HOVER"
    arm_throttle = 0.0
    # A ground station that reconnects (a campaign's verification flight after the
    # identification) finds the GCS failsafe still latched until the vehicle has heard its
    # heartbeats; ArduCopter refuses to arm meanwhile ("Arm: GCS failsafe on").
    transient_arm_refusals = ("GCS failsafe on",)
    log_settle_s = 2.0
    # AP_Logger ignores LOG_REQUEST_* while armed ("Disarm for log download").
    log_served_armed = False
    default_mission = "arducopter_hexa.toml"
    # Its MAVFTP keeps one session, and burst reads on it ran at a tenth of the rate of
    # LOG_REQUEST_DATA (2 MB: 8 s against minutes); MAVFTP stays available on request.
    log_method = "log"
    log_requests_queued = False
    systemid_from = ("STABILIZE", "ACRO")
    boot_count_param = "STAT_BOOTCNT"
    systemid_leaves_itself = False
    systemid_end_texts = ("SystemID Stopped", "SystemID Parameter Error")
    systemid_finished_text = "SystemID Finished"
    # About 3.5 kB/s of vehicle time: a telemetry radio (57600 baud) carries it, and on a
    # link near its limit ArduPilot drops what does not fit, COMMAND_ACKs included (arming
    # went unanswered with twice these rates and every classic stream on top).
    stream_rates_hz = {
        M.MAVLINK_MSG_ID_ATTITUDE: 25.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 5.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 2.0,
        M.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 5.0,
        M.MAVLINK_MSG_ID_SCALED_IMU: 5.0,
    }

    @classmethod
    def matches(cls, identity) -> bool:
        return identity.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and super().matches(identity)

    rc_map_params = ("RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW")

    def channel_map(self, params: Mapping[str, float]) -> tuple[int, int, int, int]:
        chans = [
            int(params.get(n, d)) for n, d in zip(self.rc_map_params, (1, 2, 3, 4), strict=True)
        ]
        return (chans[0], chans[1], chans[2], chans[3])

    def throttle_stick_for(self, throttle: float, params: Mapping[str, float]) -> float:
        """Stick (0…1 of 1000–2000 µs) giving ``throttle`` in STABILIZE/ACRO/SYSTEMID.

        ArduCopter scales the throttle channel from RCn_MIN plus its dead zone to
        RCn_MAX into 0…1000 and applies the hover-centred expo of
        :func:`pilot_throttle` with MOT_THST_HOVER.
        """
        ch = self.channel_map(params)[2]
        lo = float(params.get(f"RC{ch}_MIN", 1000.0))
        hi = float(params.get(f"RC{ch}_MAX", 2000.0))
        dz = float(params.get(f"RC{ch}_DZ", THROTTLE_DZ_DEFAULT))
        hover = float(params.get("MOT_THST_HOVER", 0.35))
        x = stick_input_for(throttle, hover)
        pwm = lo + dz + x * (hi - lo - dz)
        return min(max((pwm - 1000.0) / 1000.0, 0.0), 1.0)

    def angle_max_deg(self, params: Mapping[str, float]) -> float:
        return float(params["ANGLE_MAX"]) / 100.0

    def yaw_rate_max_dps(self, params: Mapping[str, float]) -> float:
        for name in ("PILOT_Y_RATE", "ACRO_Y_RATE"):
            if name in params and params[name] > 0:
                return float(params[name])
        return 202.5

    def sid_param_groups(self, m) -> list[dict[str, float]]:
        amp = float(m.amplitude)
        if m.input == "output":
            amp *= self.sid_output_per_percent
        # SID_AXIS first: the others are hidden (and refused) while it is 0.
        return [
            {"SID_AXIS": float(SID_AXES[(m.axis, m.input)])},
            {
                "SID_MAGNITUDE": amp,
                "SID_F_START_HZ": float(m.f_start_hz),
                "SID_F_STOP_HZ": float(m.f_stop_hz),
                "SID_T_REC": float(m.duration_s),
                "SID_T_FADE_IN": float(m.fade_s),
                "SID_T_FADE_OUT": float(m.fade_s),
            },
        ]

    def sid_length_s(self, m) -> float:
        # It ends after the delay, fade-in, two periods at the start frequency, the
        # recording and the fade-out (the chirp itself is over after SID_T_REC).
        return SYSTEMID_DELAY_S + 2.0 * m.fade_s + 2.0 / m.f_start_hz + m.duration_s

    def hover_throttle(self, measured: float | None, params: Mapping[str, float]) -> float:
        # VFR_HUD reports the throttle in whole percent, cut off (not rounded).
        return super().hover_throttle(None if measured is None else measured + 0.005, params)

    def campaign_params(self, params: Mapping[str, float], mission) -> dict[str, float]:
        mask = int(params.get("LOG_BITMASK", 0))
        # RATE at the loop rate always; the PID messages too unless the mission chose its
        # messages itself (the verification flight leaves them out: its log keeps more of
        # its RATE records).
        chosen = mission is not None and "LOG_BITMASK" in getattr(mission, "params", {})
        wanted = mask | LOG_ATTITUDE_FAST | LOG_ATTITUDE_MED | (0 if chosen else LOG_PID)
        out = {}
        if getattr(mission, "fast_gyro_log", False):
            # the gyro pre- and post-filter at its rate for the filter design: the batch
            # sampler, on every firmware, and CTUN (the throttle a throttle notch follows).
            # Raw IMU logging (INS_RAW_LOG_OPT, LOG_BITMASK's IMU_RAW) streams GYR and ACC
            # of every IMU, some 200 kB/s of vehicle time on top of the flight's 180: at 10x
            # on a loaded machine the SITL's logger wrote about half and dropped the rest
            # (DSF.Dp), which cut the GYR series into pieces shorter than a batch. The
            # sampler posts a batch's records slowly (INS_LOG_BAT_LGIN) and posts a record
            # the logger refused again, so its batches are whole however loaded the logger
            # (see BATCH_SAMPLER_PARAMS).
            wanted |= LOG_CTUN
            out |= {n: x for n, x in BATCH_SAMPLER_PARAMS.items() if params.get(n) != x}
        if wanted != mask:
            out["LOG_BITMASK"] = float(wanted)
        rates = mission is not None and mission.path == "pilot"
        if rates and any(m.input == "rate" for m in mission.manoeuvres):
            # ACRO's trainer adds a levelling rate to the pilot's (ACRO_TRAINER 1, 2): the
            # rate target would no longer be the step the sticks fly.
            if params.get("ACRO_TRAINER", 0.0) != 0.0:
                out["ACRO_TRAINER"] = 0.0
        return out

    restore_last = ("SID_AXIS",)

    def campaign_reboot_params(
        self, before: Mapping[str, float], settings: Mapping[str, float]
    ) -> list[str]:
        """The batch sampler switched on (``INS_LOG_BAT_MASK`` from 0) or resized: it is
        allocated at boot, and the vehicle refuses to arm until then. A mask put back to 0
        needs no reboot (the sampler stops)."""
        if float(settings.get("INS_LOG_BAT_MASK", before.get("INS_LOG_BAT_MASK", 0.0))) == 0:
            return []
        return [
            n
            for n in BOOT_PARAMS
            if n in settings and float(before.get(n, 0.0)) != float(settings[n])
        ]

    def flight_failsafe(
        self, params: Mapping[str, float], path: str
    ) -> tuple[dict[str, float], str]:
        """LAND on a lost ground station from every mode, overrides held until then.

        ArduCopter's GCS failsafe (FS_GCS_ENABLE, FS_GCS_TIMEOUT of its own time after the
        last heartbeat of SYSID_MYGCS) clears the RC overrides and, unless FS_OPTIONS says
        to continue (its default does in pilot-controlled modes), switches to LAND, which
        disarms once landed. Overrides that timed out first (RC_OVERRIDE_TIME) would hand
        STABILIZE, ACRO and SYSTEMID the radio's throttle (none at all in its SITL) before
        the failsafe acts: they never time out during the flight.
        """
        out = {"FS_GCS_ENABLE": FS_GCS_LAND, "RC_OVERRIDE_TIME": -1.0}
        options = int(params.get("FS_OPTIONS", 0))
        if options & FS_OPTION_GCS_CONTINUE_PILOT:
            out["FS_OPTIONS"] = float(options & ~FS_OPTION_GCS_CONTINUE_PILOT)
        timeout = float(params.get("FS_GCS_TIMEOUT", FS_GCS_TIMEOUT_MAX))
        if timeout > FS_GCS_TIMEOUT_MAX:
            out["FS_GCS_TIMEOUT"] = FS_GCS_TIMEOUT_MAX
        why = (
            f"LAND {min(timeout, FS_GCS_TIMEOUT_MAX):g} s of vehicle time after the last "
            "heartbeat from every mode, SYSTEMID, ACRO and STABILIZE included; the RC "
            "overrides last until then"
        )
        return out, why

    rate_output_limit = 1.0
    has_autotune_mode = True
    # Yaw flies its steps in ACRO under the attitude hold (ATC_ANG_YAW_P), which adds the
    # heading the rate loop lagged by: designs whose flown step overshot 19 % (ζ 0.7,
    # 12 rad/s) overshot 27-34 % in the verification, against AutoTune's 21 %, rising three
    # times faster. Held to 10 % (ζ 0.9, 8 rad/s: 8 % flown) they overshot 24.8-27.0 % and
    # rose in 73-86 ms against AutoTune's 210-240 ms.
    design_overshoot_max: Mapping[str, float] = {"yaw": 10.0}
    # AC_PID has no set-point weights: P, I and D act on the (filtered) error; its target
    # shaping is the feed-forward and the target filter instead.
    setpoint_weights: tuple[str, ...] = ()
    # Two lags without a zero (the motors' and the body's) beside identification's pick: on
    # a roll campaign its process pick was a P2DIZ whose slow zero no pole pair could
    # leave, the best fit an OE whose only pole pair with the margin was slow (P 0.005,
    # rise 0.4 s, flown 110°/s RMS off its target), and a P2 fitting within a point of it
    # took 33 rad/s with P 0.12 (ArduCopter's default is 0.135).
    competing_process_types: tuple[str, ...] = ("P2",)

    def design_models(self, result: Any, params: Mapping[str, float], axis: str) -> list:
        # Roll and pitch cross over at 10-11 Hz, beyond the campaign's chirps, where only a
        # model with the gyro filter in its structure has the lag the loop flies with.
        from hexagcs.autopilots.arducopter.plantmodel import design_models

        return design_models(
            result.raw_est, result.est, result.val, params, axis, tuple(result.band_hz)
        )

    # Its System ID mode flies chirps only: rate steps and doublets are flown with the
    # sticks in ACRO (body-rate sticks, manual throttle), logged at the loop rate.
    pilot_rate_mode = "ACRO"
    verify_path = "pilot"
    verify_rate_hz = 400.0
    # Held in ACRO, a roll or pitch step tilts the vehicle (12° at 20°/s): short, the hover
    # mode levels it after; yaw, slower, needs longer to settle.
    verify_step_s = {"roll": 0.6, "pitch": 0.6, "yaw": 1.5}
    # RATE and ATT only (the campaign adds the loop-rate bit; the vehicle's own value comes
    # back after landing). With the PID messages as well, ArduPilot's SITL kept about half
    # of its 400 Hz RATE records, and a 20 ms rise spanned a handful of them.
    verify_params: Mapping[str, float] = {"LOG_BITMASK": float(LOG_ATTITUDE_MED)}

    def rate_stick(self, axis: str, rate_dps: float, params: Mapping[str, float]) -> float:
        """ACRO's stick for a body rate: the inverse of its expo curve
        rate = RATE·(1 − e)·x/(1 − e·|x|) (``ACRO_RP_RATE``/``_EXPO``, ``ACRO_Y_RATE``/``_EXPO``)
        on the stick input beyond the channel's dead zone (``RCn_DZ``, ``RCn_TRIM``,
        ``RCn_MIN``/``MAX``)."""
        if axis == "yaw":
            full = float(params.get("ACRO_Y_RATE", 202.5))
            expo = float(params.get("ACRO_Y_EXPO", 0.0))
        else:
            full = float(params.get("ACRO_RP_RATE", 360.0))
            expo = float(params.get("ACRO_RP_EXPO", 0.3))
        expo = min(max(expo, -0.95), 0.95)
        y = min(abs(rate_dps) / full, 1.0)
        x = y / ((1.0 - expo) + expo * y) if expo < 0.95 else y  # 0…1 beyond the dead zone
        ch = self.channel_map(params)[{"roll": 0, "pitch": 1, "yaw": 3}[axis]]
        trim = float(params.get(f"RC{ch}_TRIM", 1500.0))
        dz = float(params.get(f"RC{ch}_DZ", 20.0))
        if rate_dps == 0.0 or x == 0.0:
            return (trim - 1500.0) / 500.0
        if rate_dps > 0:
            pwm = trim + dz + x * (float(params.get(f"RC{ch}_MAX", 2000.0)) - trim - dz)
        else:
            pwm = trim - dz - x * (trim - dz - float(params.get(f"RC{ch}_MIN", 1000.0)))
        if params.get(f"RC{ch}_REVERSED", 0.0):
            pwm = 2.0 * trim - pwm
        return min(max((pwm - 1500.0) / 500.0, -1.0), 1.0)

    def controller_settings(self, params: Mapping[str, float], axis: str) -> dict[str, float]:
        names = self.rate_gain_names(axis)
        wanted = {
            "fltt_hz": names.filt_target,
            "flte_hz": names.filt_error,
            "fltd_hz": names.filt_derivative,
            "imax": names.imax,
            "ff": names.ff,
        }
        return {k: float(params[n]) for k, n in wanted.items() if n in params}

    def log_signals(self) -> LogSignals:
        return ARDUCOPTER_SIGNALS

    def loop_model(self) -> LoopModel:
        from hexagcs.autopilots.arducopter.controller import ArduCopterLoop

        return ArduCopterLoop()

    def envelope_advice(self, points: Any) -> dict | None:
        from hexagcs.autopilots.arducopter.envelope import arducopter_advice

        return arducopter_advice(points["points"])

    def filter_model(self) -> FilterModel:
        from hexagcs.autopilots.arducopter.filters import ArduPilotFilters

        return ArduPilotFilters()

    def rate_gain_names(self, axis: str) -> RateGainNames:
        x = AXIS_CODES[axis]
        return RateGainNames(
            p=f"ATC_RAT_{x}_P",
            i=f"ATC_RAT_{x}_I",
            d=f"ATC_RAT_{x}_D",
            imax=f"ATC_RAT_{x}_IMAX",
            ff=f"ATC_RAT_{x}_FF",
            filt_target=f"ATC_RAT_{x}_FLTT",
            filt_error=f"ATC_RAT_{x}_FLTE",
            filt_derivative=f"ATC_RAT_{x}_FLTD",
        )

    def angle_gain_names(self, axis: str) -> dict[str, str]:
        # AC_AttitudeControl's square-root controller gains, one per axis.
        return {"p": f"ATC_ANG_{AXIS_CODES[axis]}_P"}

    def rate_limit_param(self, axis: str) -> str:
        # ATC_RATE_R_MAX, _P_MAX, _Y_MAX: deg/s, 0 for no limit.
        return f"ATC_RATE_{axis[0].upper()}_MAX"

    # ATC_ANG_RLL_P, _PIT_P, _YAW_P: ArduPilot's documented range, 4.5 by default.
    angle_p_range = (3.0, 12.0)
    # Its rate controller runs at the start of the fast loop on the target the mode set
    # in the period before (see acro.py).
    angle_loop_lag = 1
    pilot_angle_mode = "STABILIZE"

    def angle_loop_form(self, params: Mapping[str, float], axis: str, rate_hz: float):
        """AC_AttitudeControl's angle loop: with the body-rate feed-forward on
        (``ATC_RATE_FF_ENAB``, its default) a stick's angle is followed by a first-order
        lag of ``ATC_INPUT_TC`` (0.15 s by default) whose rate is fed forward; off, the
        angle target takes the stick as it is."""
        from dataclasses import replace

        form = super().angle_loop_form(params, axis, rate_hz)
        if form is None:
            return None
        fed = float(params.get("ATC_RATE_FF_ENAB", 1.0)) != 0.0
        tc = max(float(params.get("ATC_INPUT_TC", 0.15)), 0.0) if fed else 0.0
        return replace(form, input_tc=tc, feedforward=fed and tc > 0.0)

    def angle_accel_max(self, params: Mapping[str, float], axis: str) -> float:
        from hexagcs.autopilots.arducopter.acro import acro_axis

        if float(params.get("ATC_RATE_FF_ENAB", 1.0)) == 0.0:
            return 0.0
        return acro_axis(params, axis).accel_max

    # -- its DataFlash logs -----------------------------------------------------------------

    log_kind = "dataflash"
    log_stretch_readable = True
    log_format = "DataFlash"
    log_types = ("RATE", "PIDR", "PIDP", "PIDY", "SIDD", "SIDS", "CTUN", "ATUN")
    log_needs = "RATE (or PIDR/P/Y, SIDD)"
    log_loop_rate_param = "SCHED_LOOP_RATE"
    saturation_fix = "lower SID_MAGNITUDE"
    closed_loop_fix = "log RATE with ROut/POut/YOut"
    coherence_fix = "fly a SYSTEMID sweep of this axis (SID_AXIS, a larger SID_MAGNITUDE)"

    def default_signals(self, log, axis: str):
        from hexagcs.autopilots.arducopter.signals import log_rate_model_signals

        return log_rate_model_signals(log, axis)

    def flown_param_names(self, axis: str) -> list[str]:
        a = AXIS_CODES[axis]
        names = [f"ATC_RAT_{a}_{k}" for k in ("P", "I", "D", "FF", "IMAX", "FLTT", "FLTE",
                                               "FLTD", "SMAX")]  # fmt: skip
        return names + ["SCHED_LOOP_RATE", "INS_GYRO_FILTER", "LOG_BITMASK"]

    def low_rate_fix(self, log) -> str:
        bitmask = log.param("LOG_BITMASK")
        bit = LOG_ATTITUDE_FAST.bit_length() - 1
        return (f"set bit {bit} (ATTITUDE_FAST) of LOG_BITMASK"
                + (f" (LOG_BITMASK {int(bitmask)} → {int(bitmask) | LOG_ATTITUDE_FAST})"
                   if bitmask is not None else "")
                + ": ArduCopter logs RATE at 10 Hz without it, at the loop rate with it; "
                "or fly SYSTEMID, which logs RATE and SIDD fast")  # fmt: skip
