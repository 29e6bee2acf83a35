"""What differs between autopilots, behind one interface: :class:`Profile`.

A profile says how one autopilot numbers and names its flight modes, which telemetry it
must be asked for, how it arms, which RC channels a ground station may override, how its
System ID mode (``SID_*``) is configured and what it logs, and what its rate controller's
parameters are called. The vehicle API, the command line, campaigns and the UI ask the
connected vehicle's profile (``vehicle.profile``) instead of testing which autopilot it is.

:class:`Identity` is what the vehicle said about itself: HEARTBEAT (autopilot, type),
AUTOPILOT_VERSION (version, custom version) and which of the profiles' marker parameters
it has. :func:`hexagcs.autopilots.identify` gathers it and picks the profile.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from hexagcs.autopilots.excitation import ExcitationFit
from hexagcs.autopilots.loopmodel import (  # noqa: F401  (re-exported: the profiles' names)
    FAST_OMEGA_GRID,
    OMEGA_GRID,
    LoopModel,
    logged_param,
)
from hexagcs.errors import UnsupportedError
from hexagcs.link.mav import COPTER_MODES, M

if TYPE_CHECKING:
    from hexagcs.autopilots.filtermodel import FilterModel

#: Axis → the three letters of the rate-controller parameters (``ATC_RAT_RLL_P``): the one
#: table every autopilot's parameter names and log fields are built from.
AXIS_CODES = {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"}


@dataclass
class KnownPlant:
    """A rate plant an autopilot's profile knows the structure of, designed on before the
    identified black boxes (:meth:`Profile.known_plants`).

    Attributes
    ----------
    model : hexagcs.ident.model.Model
        The plant, fitted to the campaign.
    about : dict or None
        What it is, for the summary (PX4's grey box: its known parts and the noise).
    predictor : callable or None
        Scores the design's candidates as the verification would measure them
        (:func:`hexagcs.tune.design.tune_axis`'s ``predictor``).
    near_fit_only : bool
        Designed on only where it fits the validation record within
        :func:`hexagcs.tune.pipeline.near_fit_pct` of identification's best.
    """

    model: Any
    about: dict | None = None
    predictor: Callable[[Any, Any], dict] | None = None
    near_fit_only: bool = False


@dataclass(frozen=True)
class Identity:
    """What a vehicle reported about itself.

    Attributes
    ----------
    autopilot, mav_type : int
        HEARTBEAT ``autopilot`` (MAV_AUTOPILOT) and ``type`` (MAV_TYPE).
    version : str
        AUTOPILOT_VERSION ``flight_sw_version`` as ``MAJOR.MINOR.PATCH[-type]`` ("" when
        the vehicle did not answer).
    custom_version : str
        ``flight_custom_version`` as text (ArduPilot: the first 8 hex digits of its git
        commit), "" when empty.
    markers : frozenset of str
        The profiles' marker parameters the vehicle has.
    """

    autopilot: int
    mav_type: int
    version: str = ""
    custom_version: str = ""
    markers: frozenset[str] = frozenset()


def version_text(flight_sw_version: int) -> str:
    """``0xMMmmPPTT`` (ArduPilot and PX4's layout) as "M.m.P", with "-dev", "-alpha",
    "-beta" or "-rc" for the release types below official (255)."""
    major = (flight_sw_version >> 24) & 0xFF
    minor = (flight_sw_version >> 16) & 0xFF
    patch = (flight_sw_version >> 8) & 0xFF
    kind = flight_sw_version & 0xFF
    suffix = ""
    if kind < 255:
        suffix = (
            "-dev" if kind < 64 else "-alpha" if kind < 128 else "-beta" if kind < 192 else "-rc"
        )
    return f"{major}.{minor}.{patch}{suffix}"


def custom_version_text(values: Any) -> str:
    """``flight_custom_version`` (8 bytes, ASCII in ArduPilot) as text, "" when empty."""
    raw = bytes(int(v) & 0xFF for v in (values or ()))
    raw = raw.split(b"\0", 1)[0]
    text = raw.decode("ascii", errors="replace")
    return text if text.isprintable() else raw.hex()


@dataclass(frozen=True)
class RateGainNames:
    """Parameter names of one axis's rate controller (None where it has no such term)."""

    p: str
    i: str
    d: str
    imax: str
    ff: str | None = None
    #: A gain on P, I and D together (PX4's ``MC_*RATE_K``).
    k: str | None = None
    filt_target: str | None = None
    filt_error: str | None = None
    filt_derivative: str | None = None
    mu: str | None = None
    spw: str | None = None
    #: The proportional term's set-point weight (hexa-sitl's ``ATC_RAT_*_SPP``).
    spp: str | None = None

    def names(self) -> dict[str, str]:
        """Term → parameter name of the terms that exist."""
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass(frozen=True)
class ReadyState:
    """Pre-arm readiness as the vehicle reports it."""

    ready: bool
    #: What still fails: unhealthy sensors from SYS_STATUS and the last pre-arm texts.
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class LogSignals:
    """Where an autopilot's log keeps the signals of a dataset (its profile names them).

    Each per-axis table maps roll/pitch/yaw (and thrust) to ``(message, field)``.
    ``u`` is the rate controller's output in ``u_unit``; ``y`` the measured rate, times
    ``y_scale`` to rad/s; ``angle``/``ref_angle``/``ref_rate`` times ``angle_scale`` to
    rad (rad/s): degrees in DataFlash logs, radians in PX4's ULog; ``truth`` a simulator's
    true rate (rad/s, optional). The excitation is ``excitation`` (deg, deg/s or output
    units, ``exc_scale`` per input to SI); when ``excitation_axis`` is None its windows are
    the stretches the message was logged; an autopilot that logs no onboard excitation has
    None (the windows stay as the campaign timed them, the ``exc`` column is zero).
    Topics and fields are named as :meth:`hexagcs.logfiles.FlightLog.tables` gives them
    (``vehicle_torque_setpoint``, ``xyz[0]``).
    """

    u: dict
    u_unit: str
    y: dict
    y_scale: float
    angle: dict
    ref_angle: dict
    ref_rate: dict
    truth: dict
    angle_scale: float = math.pi / 180.0
    excitation: tuple[str, str] | None = ("SIDD", "Targ")
    excitation_axis: str | None = "Axis"
    #: (axis, input) → the code ``excitation_axis`` logs for it (the profile's SID_AXIS).
    sid_axes: Mapping[tuple[str, str], int] = field(default_factory=dict)
    exc_scale: dict = field(default_factory=lambda: {"angle": 1.0, "rate": 1.0, "output": 1.0})
    #: The motor outputs ``(message, fields)`` and their limits, where the mixer is linear
    #: (see :mod:`hexagcs.campaigns.actuators`); None: u is taken as logged.
    motors: tuple[str, tuple[str, ...]] | None = None
    motor_limits: tuple[float, float] = (1000.0, 2000.0)
    #: Message → one with the same fields logged faster, taken where a log has it
    #: (ArduCopter 4.6 and later log ATT at 10 Hz and the same angles at the loop rate
    #: as ANG).
    faster: Mapping[str, str] = field(default_factory=dict)

    def source(self, where: tuple[str, str], log: Mapping[str, Any]) -> tuple[str, str]:
        """``where`` (message, field), or the same field of its :attr:`faster` message
        where ``log`` (message → its columns) has that message."""
        fast = self.faster.get(where[0])
        return (fast, where[1]) if fast is not None and fast in log else where

    def messages(self) -> tuple[str, ...]:
        names = {m for table in (self.u, self.y, self.angle, self.ref_angle, self.ref_rate,
                                 self.truth) for m, _ in table.values()}  # fmt: skip
        names |= {self.faster[m] for m in names if m in self.faster}
        if self.motors is not None:
            names.add(self.motors[0])
        if self.excitation is not None:
            names.add(self.excitation[0])
        return tuple(sorted(names | {"MODE"}))


class Profile(ExcitationFit):
    """One autopilot; subclasses fill in the class attributes and override what differs.

    Attributes
    ----------
    key, name : str
        Short id (``"arducopter"``) and the name shown to people (``"ArduCopter"``).
    modes : Mapping[str, int]
        Flight mode name → ``custom_mode`` number.
    marker_params : tuple of str
        Parameters only this autopilot has (asked for by name to recognise it).
    rc_map_params : tuple of str
        Parameters naming the channels of roll, pitch, throttle and yaw: the only RC
        channels hexagcs overrides (others are sent 65535, "ignore").
    sid_axes : Mapping[tuple[str, str], int]
        (axis, input) → ``SID_AXIS`` code.
    sid_signals : Mapping[str, int]
        Signal name → ``SID_SIGNAL`` code; empty where the mode has one signal (chirp)
        and no such parameter.
    sid_output_per_percent : float
        ``SID_MAGNITUDE`` of a controller-output excitation per percent of full output.
    sid_record_max_s : float
        Longest ``SID_T_REC``.
    rate_output_unit : str
        Unit of the rate controllers' output: "%" or "1" (normalised, ±1).
    """

    key: ClassVar[str] = ""
    name: ClassVar[str] = ""
    modes: ClassVar[Mapping[str, int]] = COPTER_MODES
    marker_params: ClassVar[tuple[str, ...]] = ()
    #: Parameters that say which channels the sticks are on (read on connecting).
    rc_map_params: ClassVar[tuple[str, ...]] = ()
    sid_axes: ClassVar[Mapping[tuple[str, str], int]] = {}
    sid_signals: ClassVar[Mapping[str, int]] = {}
    sid_noise: ClassVar[bool] = False
    sid_output_per_percent: ClassVar[float] = 1.0
    sid_record_max_s: ClassVar[float] = math.inf
    rate_output_unit: ClassVar[str] = "%"
    loop_rate_param: ClassVar[str] = ""
    hover_throttle_param: ClassVar[str] = ""
    #: How logs come down by default: "ftp" (MAVFTP where served) or "log" (LOG_*).
    log_method: ClassVar[str] = "ftp"
    #: LOG_REQUEST_DATA ranges are queued (else each replaces the one being served).
    log_requests_queued: ClassVar[bool] = True
    #: Bytes per LOG_REQUEST_DATA while a log streams (0: the rest of it in one request).
    log_request_chunk: ClassVar[int] = 0
    #: Where its MAVFTP server keeps the logs (:attr:`hexagcs.logs.Logs.ftp_layout`).
    log_ftp_layout: ClassVar[str] = "numbered"
    #: File-name suffix of its onboard logs (".bin" DataFlash, ".ulg" ULog).
    log_suffix: ClassVar[str] = ".bin"
    #: Vehicle seconds its last log must stay the same size before it is downloaded.
    log_settle_s: ClassVar[float] = 0.0
    #: It lists and serves the log it is writing while armed (else logs come down only
    #: once it has disarmed: ArduPilot's AP_Logger answers "Disarm for log download").
    log_served_armed: ClassVar[bool] = False
    #: The shipped mission (a file of ``missions/``) its identification campaign flies
    #: by default: the tuning screen's autotune, unless the campaign screen picks another.
    default_mission: ClassVar[str] = ""
    #: Its log ids grow with each new log (else they follow a directory scan, and a
    #: flight's log is found by its time, LOG_ENTRY's ``time_utc``).
    log_ids_chronological: ClassVar[bool] = True
    #: Throttle stick (0…1) while arming.
    arm_throttle: ClassVar[float] = 0.0
    #: Telemetry to ask for: message id → rate (Hz of vehicle time).
    stream_rates_hz: ClassVar[Mapping[int, float]] = {}
    #: Fragments of arming refusals that pass by themselves once the vehicle hears this
    #: ground station (arming is then tried again until the readiness timeout).
    transient_arm_refusals: ClassVar[tuple[str, ...]] = ()
    #: How integer parameters travel in the float field of PARAM_VALUE/PARAM_SET:
    #: "cast" (the float holds the integer's value: ArduPilot, hexa-sitl) or "bytewise"
    #: (the float's four bytes are the integer's: PX4,
    #: MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
    param_encoding: ClassVar[str] = "cast"
    #: The vehicle may serve its parameter table as ``@PARAM/param.pck`` over MAVFTP.
    params_over_ftp: ClassVar[bool] = True
    #: How a ground station's sticks reach the vehicle: "rc_override"
    #: (RC_CHANNELS_OVERRIDE on the channels of :meth:`channel_map`) or "manual_control"
    #: (MANUAL_CONTROL's normalised axes).
    manual_protocol: ClassVar[str] = "rc_override"

    def __init__(self, identity: Identity | None = None) -> None:
        self.identity = identity

    # -- recognition -------------------------------------------------------------------

    @classmethod
    def matches(cls, identity: Identity) -> bool:
        """True when ``identity`` is this autopilot."""
        return bool(set(cls.marker_params) & identity.markers)

    @property
    def label(self) -> str:
        """Name and version, e.g. "ArduCopter 4.7.0-dev (6d2ddc26)"."""
        ident = self.identity
        text = self.name
        if ident is not None and ident.version:
            text += f" {ident.version}"
            if ident.custom_version:
                text += f" ({ident.custom_version})"
        return text

    def unsupported(self, what: str) -> UnsupportedError:
        """The one-line error for something this profile does not know (exit 4)."""
        return UnsupportedError(
            f"{self.label}: hexagcs does not know {what}; campaigns and tuning support "
            "hexa-sitl, ArduCopter and PX4"
        )

    # -- modes ---------------------------------------------------------------------------

    def mode_names(self) -> dict[int, str]:
        return {v: k for k, v in self.modes.items()}

    def mode_command(self, custom_mode: int) -> tuple[float, ...]:
        """MAV_CMD_DO_SET_MODE parameters that select ``custom_mode`` (the HEARTBEAT
        number): the custom-mode flag and the number itself."""
        return (float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode))

    # -- telemetry -------------------------------------------------------------------------

    async def request_streams(self, vehicle: Any) -> None:
        """Ask for the telemetry hexagcs needs (nothing by default)."""
        for msg_id, hz in self.stream_rates_hz.items():
            await vehicle.action.set_message_interval(msg_id, hz)

    # -- arming ---------------------------------------------------------------------------

    def ready_state(self, telemetry: Any) -> ReadyState:
        """Pre-arm readiness from SYS_STATUS (MAV_SYS_STATUS_PREARM_CHECK) and texts."""
        status = telemetry.sys_status
        if status is None:
            return ReadyState(False, ("no SYS_STATUS yet",))
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        if status.present & bit and status.health & bit:
            return ReadyState(True)
        problems = [
            f"{name} unhealthy"
            for name, b in SENSOR_BITS.items()
            if status.enabled & b and not status.health & b
        ]
        problems += [t for t in telemetry.prearm_texts()]
        return ReadyState(False, tuple(dict.fromkeys(problems)) or ("pre-arm checks failing",))

    def arming_throttle(self, mode: str) -> float:
        """Throttle stick (0…1) to hold while arming in flight mode ``mode``."""
        return self.arm_throttle

    # -- failsafe while a ground station flies it ------------------------------------------

    def flight_params(self, params: Mapping[str, float], speed: float = 1.0) -> dict[str, float]:
        """Parameters (name → value, only those that differ from ``params``, the
        vehicle's) a flight flown from the ground needs: the vehicle takes the ground
        station's sticks and lands by itself when the ground station vanishes (its sticks
        and heartbeats stop) in every mode it flies. Set for the flight and restored after
        it; empty where the campaign runner's own settings do it (``FS_GCS_ENABLE``,
        ``RC_OVERRIDE_TIME``). ``speed``: the vehicle's seconds per wall second (a SITL
        faster than real time may need longer timeouts of its own time)."""
        return {}

    # -- RC --------------------------------------------------------------------------------

    def channel_map(self, params: Mapping[str, float]) -> tuple[int, int, int, int]:
        """Channels of roll, pitch, throttle, yaw."""
        return (1, 2, 3, 4)

    def throttle_stick_for(self, throttle: float, params: Mapping[str, float]) -> float:
        """Throttle stick (0…1) that gives ``throttle`` (0…1) in the manual-throttle mode
        the System ID mode is flown from."""
        return throttle

    def angle_max_deg(self, params: Mapping[str, float]) -> float:
        """Lean angle at full roll or pitch stick (deg)."""
        raise self.unsupported("its lean angle at full stick")

    def yaw_rate_max_dps(self, params: Mapping[str, float]) -> float:
        """Yaw rate at full yaw stick (deg/s)."""
        raise self.unsupported("its yaw rate at full stick")

    # -- System ID ------------------------------------------------------------------------

    def sid_param_groups(self, m: Any) -> list[dict[str, float]]:
        """``SID_*`` values that fly manoeuvre ``m`` onboard, in groups to upload in order."""
        raise self.unsupported("how its System ID mode is set up")

    def sid_length_s(self, m: Any) -> float:
        """Vehicle seconds from entering the System ID mode until it is over."""
        return m.length_s

    def sid_problems(self, m: Any) -> list[str]:
        """Why ``m`` cannot be flown onboard by this autopilot (empty when it can)."""
        problems = []
        if (m.axis, m.input) not in self.sid_axes:
            problems.append(f"{self.name} cannot excite the {m.axis} {m.input} onboard")
        if self.sid_signals and m.signal not in self.sid_signals:
            problems.append(f"{self.name}'s System ID mode has no {m.signal} signal")
        if not self.sid_signals and m.signal != "chirp":
            problems.append(
                f"{self.name}'s System ID mode flies chirps only, not a {m.signal} "
                '(use path = "pilot" for it)'
            )
        if m.noise and not self.sid_noise:
            problems.append(f"{self.name}'s System ID mode adds no noise (noise = 0)")
        if m.signal == "chirp" and m.duration_s > self.sid_record_max_s:
            problems.append(
                f"duration {m.duration_s:g} s above {self.name}'s SID_T_REC limit "
                f"{self.sid_record_max_s:g} s"
            )
        return problems

    #: Modes the System ID mode may be entered from in flight, the first preferred.
    systemid_from: ClassVar[tuple[str, ...]] = ("ALT_HOLD",)
    #: The System ID mode leaves itself when done (else it stays and is left by us).
    systemid_leaves_itself: ClassVar[bool] = True
    #: STATUSTEXT beginnings that say the excitation was stopped early.
    systemid_end_texts: ClassVar[tuple[str, ...]] = ("SystemID: stopped",)
    #: STATUSTEXT beginning that says it finished ("" where leaving the mode says it).
    systemid_finished_text: ClassVar[str] = ""
    #: STATUSTEXT beginning that says the excitation began ("" where it says nothing):
    #: an excitation shorter than the heartbeat's period can begin and end between two
    #: heartbeats, the mode never seen; this text then says it ran.
    systemid_started_text: ClassVar[str] = ""
    #: The parameter that counts the autopilot's boots ("" where it has none): a reboot
    #: is seen from it when the clock's fall was not.
    boot_count_param: ClassVar[str] = ""
    #: Modes that hold the altitude with the throttle stick at mid: a vehicle armed in one
    #: of them in the air hovers (the tuning screen's step test flies from there).
    hover_modes: ClassVar[tuple[str, ...]] = ("ALT_HOLD", "LOITER")
    #: Modes whose throttle stick is the throttle (no altitude hold).
    manual_throttle_modes: ClassVar[tuple[str, ...]] = ("STABILIZE", "ACRO")
    #: What a campaign calls the modes it flies in, by their role: the altitude-holding
    #: mode it arms and climbs in, the mode that holds position onboard, the landing.
    takeoff_mode: ClassVar[str] = "ALT_HOLD"
    position_mode: ClassVar[str] = "LOITER"
    land_mode: ClassVar[str] = "LAND"

    def hover_throttle(self, measured: float | None, params: Mapping[str, float]) -> float:
        """Hover throttle (0…1): the one measured in flight, else the vehicle's parameter."""
        if measured is not None and 0.05 < measured < 0.95:
            return measured
        return float(params.get(self.hover_throttle_param, 0.5))

    def campaign_params(self, params: Mapping[str, float], mission: Any) -> dict[str, float]:
        """Parameters a campaign sets for its flight (logging); restored afterwards."""
        return {}

    def campaign_reboot_params(
        self, before: Mapping[str, float], settings: Mapping[str, float]
    ) -> list[str]:
        """Of a campaign's ``settings`` (changed from ``before``), those that take effect
        only at boot: the campaign reboots the disarmed vehicle after setting them."""
        return []

    # -- failsafe while a ground station drives it ---------------------------------------

    #: Parameters that hide others while they are 0 (ArduCopter's SID_AXIS): restored
    #: after the rest.
    restore_last: ClassVar[tuple[str, ...]] = ()

    def flight_failsafe(
        self, params: Mapping[str, float], path: str
    ) -> tuple[dict[str, float], str]:
        """What a campaign sets for its flight so that the vehicle lands by itself from
        every mode the campaign flies (``path``: "onboard" or "pilot") when its ground
        station goes silent, and why; the values before are recorded and restored."""
        raise self.unsupported("which of its failsafes lands it when its ground station is lost")

    def log_signals(self) -> Any:
        """Where its flight log (DataFlash or ULog) keeps a dataset's signals
        (:class:`LogSignals`)."""
        raise self.unsupported("where its log keeps the rate controller's signals")

    #: Limit of the rate controllers' output in ``rate_output_unit`` (a parameter's name
    #: or a number), for the saturation share of a dataset.
    rate_output_limit: ClassVar[str | float] = 1.0

    def output_limit(self, params: Mapping[str, float]) -> float:
        lim = self.rate_output_limit
        return float(params.get(lim, 100.0)) if isinstance(lim, str) else float(lim)

    # -- rate controller ----------------------------------------------------------------

    def loop_model(self) -> LoopModel | None:
        """Its onboard rate loop as tuning, the indirect identification and the robust
        flights model it (None where hexagcs has none: it does not tune such a vehicle)."""
        return None

    def tuning_loop(self, params: Mapping[str, float]) -> Any:
        """The rate loop as the vehicle with ``params`` flies it: its loop rate and output
        limit (:class:`hexagcs.tune.checks.OnboardLoop`)."""
        from hexagcs.tune.checks import OnboardLoop

        model = self.loop_model()
        if model is None:
            raise self.unsupported("its rate controller")
        return OnboardLoop(
            rate_hz=float(params.get(self.loop_rate_param, model.rate_hz)),
            out_max=self.output_limit(params),
            autopilot=model.key,
        )

    def logged_loop(self, loop: Any, logged_hz: list[float]) -> Any:
        """``loop`` (:meth:`tuning_loop`) at the rate its log held the rate controller's
        output at (``logged_hz``, the datasets' ``hold_hz``), where the parameters do not
        say it; the parameters' rate by default."""
        return loop

    def filter_model(self) -> FilterModel:
        """Its gyro and rate-PID filters and where its log keeps the gyro, as
        ``hexagcs filters`` models them (:class:`FilterModel`)."""
        raise self.unsupported("its gyro filters")

    #: It has ArduPilot's AutoTune flight mode (``hexagcs ardupilot-autotune``).
    has_autotune_mode: ClassVar[bool] = False
    #: Settings from the plant across the envelope (a method: its folder's envelope.py).
    envelope_advice: ClassVar[Any] = None

    def rate_gain_names(self, axis: str) -> RateGainNames:
        """Parameter names of ``axis``'s rate controller."""
        raise self.unsupported("its rate controller's parameter names")

    def angle_gain_names(self, axis: str) -> dict[str, str]:
        """Term (``"p"``) → parameter name of ``axis``'s angle loop, the outer loop of the
        cascade (4.6)–(4.8); empty where hexagcs knows no such parameter."""
        return {}

    def rate_limit_param(self, axis: str) -> str:
        """Parameter holding the largest body rate the angle loop may ask of ``axis``'s
        rate loop, in deg/s ("" where hexagcs knows none)."""
        return ""

    #: Range of its angle P parameters (1/s) the angle design may choose from.
    angle_p_range: ClassVar[tuple[float, float]] = (0.5, 20.0)
    #: Periods the rate loop runs behind the angle loop's rate target (ArduCopter runs its
    #: rate controller at the start of the loop, on the target the mode set the period
    #: before): L = P·T·I·z⁻ⁿ.
    angle_loop_lag: ClassVar[int] = 0
    #: Mode whose roll and pitch sticks command angles with manual throttle (STABILIZE):
    #: the angle-step verification flies there ("" where hexagcs flies none).
    pilot_angle_mode: ClassVar[str] = ""

    def angle_loop_form(self, params: Mapping[str, float], axis: str, rate_hz: float) -> Any:
        """How ``axis``'s angle loop runs on the vehicle with ``params``
        (:class:`hexagcs.tune.angle.AngleLoopForm`): the loop rate, the rate limit, the
        command's shaping and the P range; None where the axis has no angle P."""
        from hexagcs.tune.angle import AngleLoopForm

        if not self.angle_gain_names(axis):
            return None
        limit = self.rate_limit_dps(axis, params)
        lo, hi = self.angle_p_range
        return AngleLoopForm(
            rate_hz=rate_hz,
            rate_max=math.radians(limit) if math.isfinite(limit) else math.inf,
            p_min=lo,
            p_max=hi,
        )

    def angle_accel_max(self, params: Mapping[str, float], axis: str) -> float:
        """Limit of the shaped angle command's rate change (rad/s², 0: none), as its
        angle mode flies a stick step (ArduCopter's ``ATC_ACCEL_x_MAX``)."""
        return 0.0

    def rate_limit_dps(self, axis: str, params: Mapping[str, float]) -> float:
        """``axis``'s rate limit (deg/s) from ``params``: inf where the parameter says
        "no limit" (0 or less); nan where the profile or ``params`` lacks it."""
        name = self.rate_limit_param(axis)
        if not name or name not in params:
            return math.nan
        value = float(params[name])
        return value if value > 0 else math.inf

    def controller_settings(self, params: Mapping[str, float], axis: str) -> dict[str, float]:
        """What the vehicle's rate controller of ``axis`` keeps besides P, I and D (filters,
        integrator limit, feed-forward), as :func:`hexagcs.tune.controllers.controller_for`
        takes it; what ``params`` lacks stays at the model's default."""
        return {}

    #: Design target per axis: the largest overshoot (%) of the rate step as the discrete
    #: controller flies it against the identified model
    #: (:func:`hexagcs.tune.pipeline.tune_axis`); an axis not named has none beyond the
    #: pipeline's checks.
    design_overshoot_max: ClassVar[Mapping[str, float]] = {}
    #: Set-point weights its rate controller has (the options of its loop model's
    #: controller, e.g. hexa-sitl's ``("spp", "spw")``), chosen after the poles so that the
    #: predicted rate step keeps :attr:`setpoint_overshoot_pct` (:mod:`hexagcs.tune.setpoint`);
    #: empty where it has none.
    setpoint_weights: ClassVar[tuple[str, ...]] = ()
    #: The rate step's overshoot (%) the set-point weights are chosen for.
    setpoint_overshoot_pct: ClassVar[float] = 5.0
    #: Share of the rate controller's output limit the vehicle still delivers in a rate
    #: step (its rotors clip first), where the verification's step size is chosen so that
    #: the step stays linear (:mod:`hexagcs.tune.linear_step`), and the set-point weights
    #: are chosen on that step; None: the standard step.
    verify_output_share: ClassVar[float | None] = None
    #: Process model types fitted besides identification's own pick, to compete for the
    #: design (:func:`hexagcs.tune.pipeline.ident_and_tune`).
    competing_process_types: ClassVar[tuple[str, ...]] = ()

    def grey_box(self, est: Any, val: Any, params: Mapping[str, float], axis: str,
                 rate_hz: float) -> tuple[Any, dict] | None:  # fmt: skip
        """The axis's rate plant built from what the vehicle's parameters say and fitted
        for the rest, (model, what it is), designed on before the identified models
        (:func:`hexagcs.tune.pipeline.ident_and_tune`); None where the profile has none.
        A third item, where there is one, scores the design's candidates as the
        verification would measure them (:func:`hexagcs.tune.design.tune_axis`'s
        ``predictor``; PX4's flies them with the gyro's noise)."""
        return None

    def design_models(self, result: Any, params: Mapping[str, float], axis: str) -> list:
        """Models of a structure the autopilot's known filters fix, fitted to the
        identification's ``result`` (:class:`hexagcs.ident.pipeline.IdentResult`) for the
        vehicle with ``params``, designed on before identification's own where they fit as
        well (:func:`hexagcs.tune.pipeline.ident_and_tune`); none by default."""
        return []

    def known_plants(self, est: Any, val: Any, result: Any, params: Mapping[str, float],
                     axis: str, rate_hz: float) -> Iterator[KnownPlant]:  # fmt: skip
        """The plants this profile knows the structure of, in the order the design tries
        them before identification's own (:func:`hexagcs.tune.pipeline.ident_and_tune`):
        the grey box (:meth:`grey_box`), then the models its known filters fix
        (:meth:`design_models`, only where they fit as well). Lazy: each comes only when the
        one before gave no design."""
        grey = self.grey_box(est, val, params, axis, rate_hz)
        if grey is not None:
            yield KnownPlant(grey[0], about=grey[1], predictor=grey[2] if len(grey) > 2 else None)
        for model in self.design_models(result, params, axis):
            yield KnownPlant(model, near_fit_only=True)

    # -- verification flight ------------------------------------------------------------

    #: Mode whose sticks command body rates, flown with manual throttle: the pilot path
    #: flies roll and pitch rate references in it ("" where hexagcs flies none).
    pilot_rate_mode: ClassVar[str] = ""
    #: How a verification flight flies its rate steps and doublets: "onboard" (the System
    #: ID mode's step and doublet) or "pilot" (the sticks, in :attr:`pilot_rate_mode`).
    verify_path: ClassVar[str] = "onboard"
    #: Dataset rate (Hz) of the verification flight: fast enough for the rise time.
    verify_rate_hz: ClassVar[float] = 60.0
    #: How long a verification rate step is held (s), per axis.
    verify_step_s: ClassVar[Mapping[str, float]] = {"roll": 1.5, "pitch": 1.5, "yaw": 1.5}
    #: Mission parameters of the verification flight.
    verify_params: ClassVar[Mapping[str, float]] = {}

    def rate_stick(self, axis: str, rate_dps: float, params: Mapping[str, float]) -> float:
        """Stick deflection (−1…1, 1500 ± 500 µs) that commands the body rate
        ``rate_dps`` on ``axis`` in :attr:`pilot_rate_mode`."""
        raise self.unsupported("its stick-to-rate curve in its rate mode")

    # -- its flight logs (``hexagcs ident LOG``) --------------------------------------------

    #: The kind of log it writes (``FlightLog.kind``: "dataflash", "ulog"), and its format's
    #: name for people.
    log_kind: ClassVar[str] = ""
    log_format: ClassVar[str] = ""
    #: A stretch of its onboard log reads on its own once the log's head is known
    #: (DataFlash: self-describing records; a ULog's data needs the whole file's layout):
    #: the tuning screen's step test fetches only the stretch.
    log_stretch_readable: ClassVar[bool] = False
    #: Messages (topics) a rate model may be read from, to decode only those.
    log_types: ClassVar[tuple[str, ...]] = ()
    #: What its log needs for a rate model, for the refusal when it has none of it.
    log_needs: ClassVar[str] = ""
    #: Its log parameter holding the rate loop's rate (Hz).
    log_loop_rate_param: ClassVar[str] = ""
    #: What to change when the input saturated, when only closed-loop data were logged,
    #: when the coherence is low.
    saturation_fix: ClassVar[str] = "fly smaller inputs"
    closed_loop_fix: ClassVar[str] = ""
    coherence_fix: ClassVar[str] = ""

    def log_type(self, topic: str) -> str:
        """The message (topic) to decode for an override's ``topic``."""
        return topic

    def default_signals(self, log: Any, axis: str) -> Any:
        """Input and output of ``axis``'s rate model in ``log``
        (:class:`hexagcs.logfiles.signals.SignalChoice`), None when it logs neither."""
        return None

    def flown_param_names(self, axis: str) -> list[str]:
        """Its log parameters of ``axis``'s rate controller and its logging."""
        return []

    def logs_loop_rate(self, params: Mapping[str, float]) -> bool:
        """Whether its log, written with ``params``, holds the rate controller's output at
        the loop's own rate (then that is the loop rate a design from the log is for)."""
        return False

    def low_rate_fix(self, log: Any) -> str:
        """What to change when its log holds the rate model's signals too slowly."""
        return "log the rate controller's output and the rate faster"


#: MAV_SYS_STATUS_SENSOR bit of the sensors worth naming when unhealthy.
SENSOR_BITS: dict[str, int] = {
    "gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "accelerometer": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "compass": M.MAV_SYS_STATUS_SENSOR_3D_MAG,
    "barometer": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "GPS": M.MAV_SYS_STATUS_SENSOR_GPS,
    "RC receiver": M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER,
    "AHRS/EKF": M.MAV_SYS_STATUS_AHRS,
    "battery": M.MAV_SYS_STATUS_SENSOR_BATTERY,
    "logging": M.MAV_SYS_STATUS_LOGGING,
}
