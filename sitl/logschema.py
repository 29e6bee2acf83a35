"""What the vehicle writes to its DataFlash log, and the block writer that does it fast.

Data messages, at the control rate (divided by LOG_RATE_DIV), named and scaled like
ArduPilot's where ArduPilot has one (angles in degrees and rates in deg/s in ATT and RATE,
as its users expect; SI elsewhere):

ATT  desired and estimated roll, pitch (deg), yaw (deg)
RATE desired and measured body rates (deg/s) and the virtual controls (%), like ArduPilot's
VCTL virtual controls Up, Uq, Ur, Uw (%) of (4.16)
IMU  filtered gyro (rad/s) and accelerometer (m/s²)
CTUN estimated altitude, target, climb rate, throttle out (0..1 of the PWM range, ArduPilot's
     ThO: what a throttle-referenced notch follows)
RCIN, RCOU  RC input and motor PWM (µs)
SIDD excitation value, instantaneous frequency and axis
SIMT simulation truth: NED position and velocity, attitude (rad), body rates (rad/s), thrust
SIMR rotor speeds (rad/s)
GYR  every IMU sample of the gyro (rad/s), with INS_RAW_LOG_OPT: ArduPilot's raw IMU record
     (I the instance: 0, and 1 for the post-filter samples when both are logged; SampleUS
     the sample's time), at the IMU rate whatever LOG_RATE_DIV
RPM  with GYR: the mean rotor speed (rpm) as an RPM sensor would give it, ArduPilot's rpm1

Rows are collected for a few control periods and written with one bulk call per message,
then flushed to the OS, so a crash loses at most the last block and never leaves a torn
record behind.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sitl.dataflash import DataFlashWriter
from sitl.fast import layout as L
from sitl.imu import RAW_POST, RAW_PRE_POST

BLOCK_TICKS = 6

_DEG = float(np.degrees(1.0))
RAD_S_TO_RPM = 60.0 / (2.0 * np.pi)


def _defs(n_rotors: int) -> dict[str, list[tuple[str, str, str, str]]]:
    rc = [(f"C{i + 1}", "H", "Y", "-") for i in range(8)]
    return {
        "ATT": [
            ("DesRoll", "f", "d", "-"),
            ("Roll", "f", "d", "-"),
            ("DesPitch", "f", "d", "-"),
            ("Pitch", "f", "d", "-"),
            ("Yaw", "f", "d", "-"),
        ],
        "RATE": [
            ("RDes", "f", "k", "-"),
            ("R", "f", "k", "-"),
            ("ROut", "f", "%", "-"),
            ("PDes", "f", "k", "-"),
            ("P", "f", "k", "-"),
            ("POut", "f", "%", "-"),
            ("YDes", "f", "k", "-"),
            ("Y", "f", "k", "-"),
            ("YOut", "f", "%", "-"),
        ],
        "VCTL": [
            ("Up", "f", "%", "-"),
            ("Uq", "f", "%", "-"),
            ("Ur", "f", "%", "-"),
            ("Uw", "f", "%", "-"),
        ],
        "IMU": [
            ("GyrX", "f", "E", "-"),
            ("GyrY", "f", "E", "-"),
            ("GyrZ", "f", "E", "-"),
            ("AccX", "f", "o", "-"),
            ("AccY", "f", "o", "-"),
            ("AccZ", "f", "o", "-"),
        ],
        "CTUN": [
            ("Alt", "f", "m", "-"),
            ("DAlt", "f", "m", "-"),
            ("CRt", "f", "n", "-"),
            ("ThO", "f", "-", "-"),
        ],
        "RCIN": rc,
        "RCOU": rc,
        "SIDD": [("Targ", "f", "-", "-"), ("F", "f", "z", "-"), ("Axis", "B", "-", "-")],
        "SIMT": [
            ("X", "f", "m", "-"),
            ("Y", "f", "m", "-"),
            ("Z", "f", "m", "-"),
            ("VN", "f", "n", "-"),
            ("VE", "f", "n", "-"),
            ("VD", "f", "n", "-"),
            ("Roll", "f", "r", "-"),
            ("Pitch", "f", "r", "-"),
            ("Yaw", "f", "r", "-"),
            ("P", "f", "E", "-"),
            ("Q", "f", "E", "-"),
            ("R", "f", "E", "-"),
            ("Thr", "f", "N", "-"),
        ],
        "SIMR": [(f"O{i + 1}", "f", "E", "-") for i in range(n_rotors)],
        "GYR": [
            ("I", "B", "#", "-"),
            ("SampleUS", "Q", "s", "F"),
            ("GyrX", "f", "E", "-"),
            ("GyrY", "f", "E", "-"),
            ("GyrZ", "f", "E", "-"),
        ],
        "RPM": [("rpm1", "f", "q", "-")],
    }


#: Messages written only with the IMU record (INS_RAW_LOG_OPT).
RAW_ONLY = ("GYR", "RPM")


def throttle_out(u_w: np.ndarray) -> np.ndarray:
    """The throttle out, 0..1 of the PWM range, from the virtual throttle Uw (%): the
    motors' mean PWM is 1500 + 5 Uw µs (4.16)."""
    return np.clip((np.asarray(u_w) + 100.0) / 200.0, 0.0, 1.0)


def gyro_columns(
    time_us: np.ndarray, imu: np.ndarray, nsub: int, imu_hz: float, raw_opt: int
) -> list[np.ndarray] | None:
    """GYR columns for the IMU samples of a block of control periods starting at
    ``time_us`` (``nsub`` samples each, the ``s``-th taken ``(s + 1)/imu_hz`` after its
    period's start), as INS_RAW_LOG_OPT asks: pre-filter (instance 0), post-filter only
    (bit 2), or both (bit 3: post-filter under instance 1). None without samples."""
    if raw_opt == 0 or imu.shape[0] == 0:
        return None
    offs = np.rint(np.arange(1, nsub + 1) * 1e6 / imu_hz).astype(np.uint64)
    t = (np.asarray(time_us, dtype=np.uint64)[:, None] + offs[None, :]).reshape(-1)
    kinds = []
    if raw_opt & RAW_PRE_POST:
        kinds = [(0, 0), (1, 3)]
    elif raw_opt & RAW_POST:
        kinds = [(0, 3)]
    else:
        kinds = [(0, 0)]
    cols: list[list[np.ndarray]] = [[] for _ in range(6)]
    for inst, c in kinds:
        cols[0].append(t)
        cols[1].append(np.full(t.size, inst))
        cols[2].append(t)
        for j in range(3):
            cols[3 + j].append(imu[:, c + j])
    if len(kinds) == 2:
        # interleave: each sample's pre- then post-filter record, in time order
        return [np.stack(c, axis=1).reshape(-1) for c in cols]
    return [c[0] for c in cols]


def columns_from_records(
    time_us: np.ndarray,
    rec: np.ndarray,
    rcin: np.ndarray,
    freq: np.ndarray,
    axis: np.ndarray,
    n_rotors: int,
) -> dict[str, list[np.ndarray]]:
    """Per-message column lists for a block of kernel records (rows = control periods)."""
    t = time_us.astype(np.uint64)
    d = _DEG
    pwm = np.zeros((rec.shape[0], 8))
    pwm[:, :n_rotors] = rec[:, L.R_PWM : L.R_PWM + n_rotors]
    tr = L.R_TRUTH
    return {
        "ATT": [
            t,
            rec[:, L.R_ROLL_CMD] * d,
            rec[:, L.R_ROLL] * d,
            rec[:, L.R_PITCH_CMD] * d,
            rec[:, L.R_PITCH] * d,
            rec[:, L.R_YAW] * d,
        ],
        "RATE": [
            t,
            rec[:, L.R_PDES] * d,
            rec[:, L.R_P] * d,
            rec[:, L.R_UP],
            rec[:, L.R_PDES + 1] * d,
            rec[:, L.R_P + 1] * d,
            rec[:, L.R_UQ],
            rec[:, L.R_PDES + 2] * d,
            rec[:, L.R_P + 2] * d,
            rec[:, L.R_UR],
        ],
        "VCTL": [t, rec[:, L.R_UP], rec[:, L.R_UQ], rec[:, L.R_UR], rec[:, L.R_UW]],
        "IMU": [
            t,
            rec[:, L.R_P],
            rec[:, L.R_P + 1],
            rec[:, L.R_P + 2],
            rec[:, L.R_AX],
            rec[:, L.R_AX + 1],
            rec[:, L.R_AX + 2],
        ],
        "CTUN": [
            t,
            rec[:, L.R_ALT],
            rec[:, L.R_ALT_TGT],
            rec[:, L.R_CLIMB],
            throttle_out(rec[:, L.R_UW]),
        ],
        "RCIN": [t] + [rcin[:, i] for i in range(8)],
        "RCOU": [t] + [np.rint(pwm[:, i]) for i in range(8)],
        "SIDD": [t, rec[:, L.R_EXC], freq, axis],
        "SIMT": [t] + [rec[:, tr + i] for i in range(12)] + [rec[:, L.R_THRUST]],
        "SIMR": [t] + [rec[:, L.R_OMEGA + i] for i in range(n_rotors)],
    }


class LogWriter:
    """Buffers control-period records and writes them as DataFlash blocks."""

    def __init__(
        self,
        writer: DataFlashWriter,
        n_rotors: int,
        rate_div: int = 1,
        hole_ms: float = 0.0,
        hole_period_s: float = 1.0,
        hole_until_s: float = 0.0,
        raw_opt: int = 0,
        nsub: int = 1,
        imu_hz: float = 0.0,
    ) -> None:
        self.w = writer
        # The IMU record (INS_RAW_LOG_OPT): its samples per period and rate.
        self.raw_opt, self.nsub, self.imu_hz = int(raw_opt), int(nsub), float(imu_hz)
        self.n_rotors = n_rotors
        self.rate_div = max(1, rate_div)
        self.holes(hole_ms, hole_period_s, hole_until_s)
        for name, fields in _defs(n_rotors).items():
            if name not in RAW_ONLY or self.raw_opt:
                self.w.define(name, fields)
        self._count = 0
        self._t: list[int] = []
        self._rec: list[np.ndarray] = []
        self._rc: list[Sequence[int]] = []
        self._freq: list[float] = []
        self._axis: list[int] = []
        self._imu: list[np.ndarray] = []

    def holes(self, hole_ms: float, hole_period_s: float, hole_until_s: float = 0.0) -> None:
        """Drop the records for ``hole_ms`` at the start of every ``hole_period_s``, before
        the vehicle time ``hole_until_s`` only (0: at every time): SIM_LOG_HOLE_*."""
        self.hole_us = int(round(hole_ms * 1000.0))
        self.hole_period_us = max(1, int(round(hole_period_s * 1e6)))
        self.hole_until_us = int(round(hole_until_s * 1e6)) if hole_until_s > 0 else None

    @property
    def path(self):
        return self.w.path

    def header(self, time_us: int, params: Mapping[str, float], frame: str, mode: int) -> None:
        # "ArduCopter" lets pymavlink's tools name the modes of MODE records.
        self.w.write_message(time_us, f"ArduCopter V4.5-compatible hexagcs SITL ({frame})")
        if self.raw_opt:
            # one gyro, as ArduPilot logs its ids: readers count the gyros by them
            params = {**params, "INS_GYR_ID": 1.0}
        self.w.write_params(params, time_us)
        self.w.write_mode(time_us, mode, 0)
        self.w.flush()

    def message(self, time_us: int, text: str) -> None:
        self._drain()
        self.w.write_message(time_us, text[:64])

    def mode(self, time_us: int, mode: int) -> None:
        self._drain()
        self.w.write_mode(time_us, mode, 1)

    def param(self, time_us: int, name: str, value: float) -> None:
        self._drain()
        self.w.write_params({name: value}, time_us)

    def append(
        self,
        time_us: int,
        rec: np.ndarray,
        rcin: Sequence[int],
        freq: float,
        axis: int,
        imu: np.ndarray | None = None,
    ):
        """One control period; ``imu`` its IMU samples (logged at every period)."""
        self._count += 1
        if self._in_hole(time_us):
            return
        if self.raw_opt and imu is not None and imu.shape[0]:
            cols = gyro_columns(np.array([time_us]), imu, self.nsub, self.imu_hz, self.raw_opt)
            self._imu.append(cols)
        if (self._count - 1) % self.rate_div:
            if len(self._imu) >= BLOCK_TICKS:
                self.flush()
            return
        self._t.append(time_us)
        self._rec.append(rec.copy())
        self._rc.append(rcin[:8])
        self._freq.append(freq)
        self._axis.append(axis)
        if len(self._t) >= BLOCK_TICKS:
            self.flush()

    def append_block(
        self,
        time_us: np.ndarray,
        rec: np.ndarray,
        rcin: np.ndarray,
        freq: np.ndarray,
        axis: np.ndarray,
        imu: np.ndarray | None = None,
    ) -> None:
        """Write many control periods at once (headless runs); ``imu`` their IMU samples."""
        self._drain()
        sel = np.zeros(len(time_us), dtype=bool)
        sel[:: self.rate_div] = True
        if self.hole_us:
            sel &= ~self._in_hole(np.asarray(time_us, dtype=np.int64))
        cols = columns_from_records(
            time_us[sel], rec[sel], rcin[sel], freq[sel], axis[sel], self.n_rotors
        )
        for name, c in cols.items():
            self.w.write_many(name, c)
        self._write_rpm(time_us[sel], rec[sel])
        if self.raw_opt and imu is not None and imu.shape[0]:
            keep = ~self._in_hole(np.asarray(time_us, dtype=np.int64)) if self.hole_us else None
            t = np.asarray(time_us)
            rows = imu.reshape(len(t), self.nsub, L.N_IMU)
            if keep is not None:
                t, rows = t[keep], rows[keep]
            g = gyro_columns(t, rows.reshape(-1, L.N_IMU), self.nsub, self.imu_hz, self.raw_opt)
            if g is not None:
                self.w.write_many("GYR", g)

    def _write_rpm(self, time_us: np.ndarray, rec: np.ndarray) -> None:
        """RPM records with the IMU record: what the notch's rotor-speed modes follow."""
        if self.raw_opt and len(time_us):
            omega = rec[:, L.R_OMEGA : L.R_OMEGA + self.n_rotors].mean(axis=1)
            self.w.write_many("RPM", [np.asarray(time_us, dtype=np.uint64), omega * RAD_S_TO_RPM])

    def _in_hole(self, time_us):
        if self.hole_us <= 0:
            return False
        hole = (time_us % self.hole_period_us) < self.hole_us
        if self.hole_until_us is not None:
            hole = hole & (time_us < self.hole_until_us)
        return hole

    def _drain(self) -> None:
        blocks = [g for g in self._imu if g is not None]
        if blocks:
            self.w.write_many("GYR", [np.concatenate(c) for c in zip(*blocks, strict=True)])
        self._imu = []
        if not self._t:
            return
        t = np.asarray(self._t, dtype=np.uint64)
        rec = np.stack(self._rec)
        rc = np.asarray(self._rc, dtype=float)
        cols = columns_from_records(
            t, rec, rc, np.asarray(self._freq), np.asarray(self._axis), self.n_rotors
        )
        for name, c in cols.items():
            self.w.write_many(name, c)
        self._write_rpm(t, rec)
        self._t, self._rec, self._rc, self._freq, self._axis = [], [], [], [], []

    def flush(self) -> None:
        self._drain()
        self.w.flush()

    def close(self) -> None:
        self._drain()
        self.w.close()
