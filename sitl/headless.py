"""Headless scenarios: parameters, stick or excitation inputs, duration and seed in;
time series out, as fast as the CPU allows.

Inputs are known in advance, so the whole run goes through the compiled kernel in large
blocks; no MAVLink, no wall clock. Arming and modes are given per control period instead
of being decided by failsafes (those belong to :class:`sitl.vehicle.Vehicle`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sitl.core import SimCore
from sitl.fast import layout as L
from sitl.flight.modes import ALT_HOLD, STABILIZE
from sitl.flight.throttle import throttle_for
from sitl.params import defaults

BLOCK = 6000  # control periods per kernel call


@dataclass
class Scenario:
    """What to simulate.

    Attributes
    ----------
    duration : float
        Simulated seconds.
    params : mapping
        Parameter values that differ from the defaults.
    seed : int
        Seed of every random number.
    mode : int or callable
        Flight mode number, or ``f(t) -> modes`` for an array of times.
    sticks : callable, optional
        ``f(t) -> (n, 4)`` array of roll, pitch, yaw in [−1, 1] and throttle in [0, 1].
        Default: centred sticks; throttle mid in altitude modes, hover in STABILIZE.
    excitation : callable, optional
        ``f(t) -> (values, axes)``: excitation value (SI: rad, rad/s or %) and SID_AXIS
        code per control period.
    start_altitude : float
        0 starts on the ground; > 0 starts armed, level and in trimmed hover at that height.
    armed : bool
        Armed for the whole run.
    poshold : float
        Gain scale of the horizontal position hold (0 off, 1 LOITER's gains); LOITER mode
        holds position by itself.
    rate_only : bool
        With a roll or pitch rate excitation (axis 7, 8), bypass that axis's angle loop.
    log_path : Path, optional
        Write the onboard DataFlash log there.
    """

    duration: float
    params: Mapping[str, float] = field(default_factory=dict)
    seed: int = 0
    mode: int | Callable[[np.ndarray], np.ndarray] = ALT_HOLD
    sticks: Callable[[np.ndarray], np.ndarray] | None = None
    excitation: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    poshold: float = 0.0
    rate_only: bool = False
    start_altitude: float = 0.0
    armed: bool = True
    log_path: Path | None = None


@dataclass
class SimResult:
    """Time series of a headless run; one row per control period, SI units."""

    t: np.ndarray
    rec: np.ndarray
    inputs: np.ndarray
    n_rotors: int
    control_hz: float
    params: dict[str, float]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.rec[:, _COLUMNS[name]]

    @property
    def names(self) -> list[str]:
        return list(_COLUMNS)

    @property
    def pwm(self) -> np.ndarray:
        return self.rec[:, L.R_PWM : L.R_PWM + self.n_rotors]

    @property
    def rotor_speed(self) -> np.ndarray:
        return self.rec[:, L.R_OMEGA : L.R_OMEGA + self.n_rotors]


_COLUMNS = {
    "roll_cmd": L.R_ROLL_CMD,
    "pitch_cmd": L.R_PITCH_CMD,
    "yawrate_cmd": L.R_YAWRATE_CMD,
    "roll": L.R_ROLL,
    "pitch": L.R_PITCH,
    "yaw": L.R_YAW,
    "p_des": L.R_PDES,
    "q_des": L.R_PDES + 1,
    "r_des": L.R_PDES + 2,
    "p": L.R_P,
    "q": L.R_P + 1,
    "r": L.R_P + 2,
    "up": L.R_UP,
    "uq": L.R_UQ,
    "ur": L.R_UR,
    "uw": L.R_UW,
    "ax": L.R_AX,
    "ay": L.R_AX + 1,
    "az": L.R_AX + 2,
    "alt": L.R_ALT,
    "climb": L.R_CLIMB,
    "alt_target": L.R_ALT_TGT,
    "excitation": L.R_EXC,
    "x": L.R_TRUTH,
    "y": L.R_TRUTH + 1,
    "z": L.R_TRUTH + 2,
    "vn": L.R_TRUTH + 3,
    "ve": L.R_TRUTH + 4,
    "vd": L.R_TRUTH + 5,
    "true_roll": L.R_TRUTH + 6,
    "true_pitch": L.R_TRUTH + 7,
    "true_yaw": L.R_TRUTH + 8,
    "true_p": L.R_TRUTH + 9,
    "true_q": L.R_TRUTH + 10,
    "true_r": L.R_TRUTH + 11,
    "on_ground": L.R_GROUND,
    "thrust": L.R_THRUST,
}


def merged_params(overrides: Mapping[str, float]) -> dict[str, float]:
    """Defaults with ``overrides`` applied, each checked against its declaration."""
    from sitl.params import registry

    decl = {p.name: p for p in registry()}
    out = defaults()
    for name, value in overrides.items():
        if name not in decl:
            raise KeyError(f"unknown parameter {name}")
        why = decl[name].check(value)
        if why:
            raise ValueError(why)
        out[name] = float(value)
    return out


def hover_stick(params: Mapping[str, float]) -> float:
    """Throttle stick position that hovers in STABILIZE, from (4.11) and the trim."""
    core_trim = SimCore(params).trim
    return throttle_for(core_trim.u_w, params["THR_EXPO"], params["THR_ULIM"])


def start_in_hover(core: SimCore, altitude: float) -> None:
    """Put the vehicle in trimmed, level hover at ``altitude`` metres."""
    trim = core.trim
    core.x[2] = -altitude
    core.x[12:] = trim.omega
    core.aux[L.AX_GROUND] = 0.0
    core.aux[L.AX_ESC_V : L.AX_ESC_V + core.n_rotors] = trim.voltage
    core.aux[L.AX_ACC + 2] = -core.plant.gravity
    core.ring[:, :] = trim.pwm
    core.cm[L.CM_ALT] = altitude
    core.cm[L.CM_ALT_TGT] = altitude
    core.cm[L.CM_LAST_ARMED] = 1.0
    core.cm[L.CM_LAST_UW] = trim.u_w
    core.cm[L.CM_ALT_I] = (trim.u_w - core.params["THR_HOVER"]) / max(
        core.params["PSC_ACCZ_K"], 1e-6
    )


def build_inputs(sc: Scenario, params: Mapping[str, float], t: np.ndarray) -> np.ndarray:
    """The per-period input matrix of the kernel for a scenario."""
    n = len(t)
    inp = np.zeros((n, L.IN_SIZE))
    mode = sc.mode(t) if callable(sc.mode) else np.full(n, sc.mode)
    inp[:, L.IN_MODE] = mode
    inp[:, L.IN_ARMED] = 1.0 if sc.armed else 0.0
    inp[:, L.IN_POSHOLD] = sc.poshold
    inp[:, L.IN_RATE_ONLY] = 1.0 if sc.rate_only else 0.0
    if sc.sticks is not None:
        s = np.asarray(sc.sticks(t), dtype=float)
        inp[:, L.IN_ROLL], inp[:, L.IN_PITCH] = s[:, 0], s[:, 1]
        inp[:, L.IN_YAW], inp[:, L.IN_THR] = s[:, 2], s[:, 3]
    else:
        hover = hover_stick(params)
        inp[:, L.IN_THR] = np.where(mode == STABILIZE, hover, 0.5)
    if sc.excitation is not None:
        values, axes = sc.excitation(t)
        inp[:, L.IN_EXC] = values
        inp[:, L.IN_EXC_AXIS] = axes
    return inp


def run_scenario(sc: Scenario) -> SimResult:
    """Run a scenario; returns one row per control period."""
    params = merged_params(sc.params)
    core = SimCore(params, seed=sc.seed)
    if sc.start_altitude > 0:
        start_in_hover(core, sc.start_altitude)
    n = int(round(sc.duration * core.control_hz))
    t = np.arange(n) / core.control_hz
    inputs = build_inputs(sc, params, t)
    log = None
    if sc.log_path is not None:
        from sitl.dataflash import DataFlashWriter
        from sitl.logschema import LogWriter

        log = LogWriter(
            DataFlashWriter(sc.log_path, close_target=True),
            core.n_rotors,
            int(params["LOG_RATE_DIV"]),
            hole_ms=params["SIM_LOG_HOLE_MS"],
            hole_period_s=params["SIM_LOG_HOLE_S"],
            hole_until_s=params["SIM_LOG_HOLE_END"],
            raw_opt=int(params["INS_RAW_LOG_OPT"]),
            nsub=core.nsub,
            imu_hz=core.imu_rate_hz,
        )
        log.header(0, params, "headless", int(inputs[0, L.IN_MODE]) if n else 0)
    recs = []
    for a in range(0, n, BLOCK):
        b = min(a + BLOCK, n)
        rec = core.run(inputs[a:b])
        recs.append(rec)
        if log is not None:
            t_us = np.rint(t[a:b] * 1e6).astype(np.uint64)
            zeros = np.zeros(b - a)
            log.append_block(
                t_us,
                rec,
                np.zeros((b - a, 8)),
                zeros,
                inputs[a:b, L.IN_EXC_AXIS],
                core.imu_samples,
            )
            log.flush()
    if log is not None:
        log.close()
    rec = np.concatenate(recs) if recs else np.zeros((0, L.R_SIZE))
    return SimResult(
        t=t,
        rec=rec,
        inputs=inputs,
        n_rotors=core.n_rotors,
        control_hz=core.control_hz,
        params=params,
    )
