"""hexa-sitl, the simulated hexarotor of this project (``sitl/``).

It numbers its modes as ArduCopter, streams its telemetry unasked, logs its virtual
controls (VCTL, %), and its System ID mode takes every signal of the thesis (chirp,
doublet, step, multisine) with noise, amplitudes of controller outputs in percent.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from hexagcs.autopilots.base import (
    AXIS_CODES,
    LogSignals,
    LoopModel,
    Profile,
    RateGainNames,
    ReadyState,
)
from hexagcs.autopilots.hexa_sitl.signals import HEXA_SITL_SIGNALS, SID_AXES, SID_SIGNALS
from hexagcs.link.mav import M

if TYPE_CHECKING:
    from hexagcs.autopilots.filtermodel import FilterModel


#: Highest velocity-loop bandwidth (rad/s) of the excitation's position hold: 0.1 Hz.
HOLD_BAND_RAD_S = 0.2 * 3.141592653589793


class HexaSitl(Profile):
    key = "hexa_sitl"
    log_stretch_readable = True  # DataFlash, as ArduPilot's
    name = "hexa-sitl"
    marker_params = ("LOG_SIM_TRUTH", "SCHED_LOOP_HZ")
    sid_axes = SID_AXES
    sid_signals = SID_SIGNALS
    sid_noise = True
    sid_output_per_percent = 1.0
    sid_record_max_s = 3600.0
    rate_output_unit = "%"
    loop_rate_param = "SCHED_LOOP_HZ"
    hover_throttle_param = "THR_HOVER"
    # Its altitude-holding modes arm at mid stick as well; the campaign climbs from there.
    arm_throttle = 0.5
    systemid_from = ("LOITER", "ALT_HOLD")
    systemid_leaves_itself = True
    systemid_end_texts = ("SystemID: stopped",)
    systemid_started_text = "SystemID: axis"
    # Its System ID mode steps the rate loop alone (the angle loop stepped aside).
    verify_path = "onboard"
    verify_rate_hz = 60.0
    verify_step_s = {"roll": 1.5, "pitch": 1.5, "yaw": 1.5}
    verify_params = {"SID_RATE_ONLY": 1.0}
    # No overshoot target (design_overshoot_max): the PID's zeros and the rate plants'
    # slow unstable pole make 15-21 % at the least with the margin on most models, so an
    # 8 % target only warned, and where it bound it took slower pairs that flew 5 points
    # over their prediction (docs/tuning.md). Its PID's set-point weights do what the
    # target could not: chosen after the poles (hexagcs.tune.setpoint), they move the zeros
    # the reference sees and bring the predicted rate step to 5 % without moving the poles.
    setpoint_weights = ("spp", "spw")
    setpoint_overshoot_pct = 5.0
    # A yaw step of four times the inertia held ATC_OUT_MAX's 100 % for 1.3 s, and the
    # vehicle delivered 61-87 % of it (the mixer's rotors clip first: thrust, roll and
    # pitch take their share): a step is linear where it asks for no more than 60 %.
    verify_output_share = 0.6
    # The log being written is served while armed, up to the request (sitl/link/logs.py).
    log_served_armed = True
    default_mission = "linear_sim.toml"

    def campaign_params(self, params: Mapping[str, float], mission) -> dict[str, float]:
        # Its own slow position loop during the excitation (ArduCopter has none).
        want = 1.0 if mission.position_hold else 0.0
        out = {} if params.get("SID_POSHOLD") == want else {"SID_POSHOLD": want}
        if getattr(mission, "fast_gyro_log", False):
            out["INS_RAW_LOG_OPT"] = 8.0  # every IMU sample, pre- and post-filter (GYR)
        return out

    def thrust_headroom(self, throttle: float) -> float:
        # Its reported throttle is Uw of (4.12); every rotor is commanded 50 % + Uw/2 of
        # its range before the attitude's share.
        return (1.0 - throttle) / 2.0

    def excitation_hold(
        self, params: Mapping[str, float], lean_rad: float, max_drift_m: float
    ) -> dict[str, float]:
        # SID_POSHOLD's loop is LOITER's at SID_POS_SCALE of its gains: proportional only,
        # so in wind it settles downwind by an offset that goes with 1/scale².
        from hexagcs.campaigns.amplitude import hold_scale

        if not params.get("SID_POSHOLD"):
            return {}
        now = float(params.get("SID_POS_SCALE", 0.3))
        scale = hold_scale(
            lean_rad,
            float(params.get("PSC_POSXY_P", 0.5)),
            float(params.get("PSC_VELXY_P", 1.0)),
            max_drift_m,
            now,
        )
        return {"SID_POS_SCALE": round(scale, 3)} if scale > now + 1e-3 else {}

    def excitation_hold_stronger(self, params: Mapping[str, float]) -> dict[str, float]:
        # Twice the gain scale, up to the one whose velocity loop (SID_POS_SCALE·PSC_VELXY_P
        # rad/s) reaches a sweep's usual lowest frequency, 0.1 Hz: at LOITER's own gains
        # the hold answered in the band and a pitch record gave no feasible design.
        if not params.get("SID_POSHOLD"):
            return {}
        now = float(params.get("SID_POS_SCALE", 0.3))
        top = HOLD_BAND_RAD_S / max(float(params.get("PSC_VELXY_P", 1.0)), 1e-3)
        want = round(min(2.0 * now, top, 1.0), 3)
        return {"SID_POS_SCALE": want} if want > now + 1e-3 else {}

    def flight_failsafe(
        self, params: Mapping[str, float], path: str
    ) -> tuple[dict[str, float], str]:
        # Far faster than real time a keep-alive stream cannot be relied on to beat the
        # override timeout (3 s of vehicle time is 60 ms at 50x: a ground station busy for
        # that long between two sticks, as on a first run while the flight kernel
        # compiles, had the radio failsafe land an angle step's flight). An override that
        # never times out still ends when its sender has been silent for FS_GCS_TIMEOUT,
        # on both paths: the excitation's (the sticks only hold the throttle) and the
        # sticks' own (STABILIZE's angle steps, the tuning screen's step test).
        del path
        out = {"FS_GCS_ENABLE": 1.0, "RC_OVERRIDE_TIME": -1.0}
        why = (
            "LAND from every mode FS_GCS_TIMEOUT after the last heartbeat; overrides kept "
            "until then"
        )
        return out, why

    def ready_state(self, telemetry) -> ReadyState:
        # No pre-arm bit: it checks when asked to arm; its sensors are always there.
        status = telemetry.sys_status
        if status is None:
            return ReadyState(False, ("no SYS_STATUS yet",))
        bad = status.enabled & ~status.health & 0xFFFFFFFF
        gyro = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        return ReadyState(not bad & gyro, () if not bad & gyro else ("IMU unhealthy",))

    def angle_max_deg(self, params: Mapping[str, float]) -> float:
        return float(params["ANGLE_MAX"])

    def yaw_rate_max_dps(self, params: Mapping[str, float]) -> float:
        return float(params["ATC_YRATE_MAX"])

    def sid_param_groups(self, m) -> list[dict[str, float]]:
        return [
            {
                "SID_AXIS": float(SID_AXES[(m.axis, m.input)]),
                "SID_SIGNAL": float(SID_SIGNALS[m.signal]),
                "SID_MAGNITUDE": float(m.amplitude),
                "SID_F_START_HZ": float(m.f_start_hz),
                "SID_F_STOP_HZ": float(m.f_stop_hz),
                "SID_T_REC": float(m.duration_s if m.signal != "doublet" else m.length_s),
                "SID_T_FADE_IN": float(m.fade_s),
                "SID_T_FADE_OUT": float(m.fade_s),
                "SID_NOISE": float(m.noise),
                "SID_NOISE_HZ": float(m.noise_hz),
                "SID_DBL_T": float(m.pulse_s),
            }
        ]

    rate_output_limit = "ATC_OUT_MAX"

    def log_signals(self) -> LogSignals:
        return HEXA_SITL_SIGNALS

    def loop_model(self) -> LoopModel:
        from hexagcs.autopilots.hexa_sitl.controller import HexaSitlLoop

        return HexaSitlLoop()

    def envelope_advice(self, points: Any) -> dict | None:
        from hexagcs.autopilots.hexa_sitl.envelope import hexa_sitl_advice

        return hexa_sitl_advice(points["points"], points["reference"])

    def filter_model(self) -> FilterModel:
        from hexagcs.autopilots.hexa_sitl.filters import HexaSitlFilters

        return HexaSitlFilters()

    def rate_gain_names(self, axis: str) -> RateGainNames:
        x = AXIS_CODES[axis]
        return RateGainNames(
            p=f"ATC_RAT_{x}_P",
            i=f"ATC_RAT_{x}_I",
            d=f"ATC_RAT_{x}_D",
            imax=f"ATC_RAT_{x}_IMAX",
            mu=f"ATC_RAT_{x}_MU",
            spw=f"ATC_RAT_{x}_SPW",
            spp=f"ATC_RAT_{x}_SPP",
        )

    def angle_gain_names(self, axis: str) -> dict[str, str]:
        # P_phi and P_theta of (4.6) and (4.8); yaw is flown on its rate alone.
        return {"p": f"ATC_ANG_{AXIS_CODES[axis]}_P"} if axis != "yaw" else {}

    def rate_limit_param(self, axis: str) -> str:
        return "ATC_YRATE_MAX" if axis == "yaw" else "ATC_RATE_MAX"

    # ATC_ANG_RLL_P and _PIT_P as the vehicle declares them; P_φ of Table 4.1 is 4.
    angle_p_range = (0.5, 50.0)
    # Its STABILIZE: angle sticks, manual throttle through (4.11).
    pilot_angle_mode = "STABILIZE"

    def hover_throttle(self, measured: float | None, params: Mapping[str, float]) -> float:
        # Its throttle (VFR_HUD) is the virtual thrust control Uw in %, THR_HOVER too.
        if measured is not None and 0.05 < measured < 0.95:
            return measured
        return float(params.get(self.hover_throttle_param, 50.0)) / 100.0

    def throttle_stick_for(self, throttle: float, params: Mapping[str, float]) -> float:
        """The stick of (4.11) that gives the virtual thrust control Uw = 100·``throttle`` %."""
        from sitl.flight.throttle import throttle_for

        u_lim = float(params.get("THR_ULIM", 100.0))
        u_w = min(max(100.0 * throttle, -u_lim), u_lim)
        stick = throttle_for(u_w, float(params.get("THR_EXPO", 0.5)), u_lim)
        return min(max(stick, 0.0), 1.0)
