"""What ArduCopter logs and how its System ID mode numbers its excitations: the one table of
its ``SID_AXIS`` codes in hexagcs."""

from __future__ import annotations

import math

from hexagcs.autopilots.base import LogSignals

#: SID_AXIS of (axis, input): 1–3 add to the roll, pitch angle and yaw rate input, 7–9 to
#: the body rate targets, 10–13 to the mixer.
SID_AXES = {
    ("roll", "angle"): 1,
    ("pitch", "angle"): 2,
    ("roll", "rate"): 7,
    ("pitch", "rate"): 8,
    ("yaw", "rate"): 9,
    ("roll", "output"): 10,
    ("pitch", "output"): 11,
    ("yaw", "output"): 12,
    ("thrust", "output"): 13,
}

DEG = math.pi / 180.0

#: RATE: RDes/R/ROut (deg/s, deg/s, ±1) and the pitch and yaw columns; ATT for the angles
#: (ANG, the same at the loop rate, where the log has it);
#: SIDD's Targ for the excitation (no axis field: its windows are the stretches SYSTEMID
#: logged with a non-zero target).
ARDUCOPTER_SIGNALS = LogSignals(
    u={"roll": ("RATE", "ROut"), "pitch": ("RATE", "POut"), "yaw": ("RATE", "YOut")},
    u_unit="1",
    y={"roll": ("RATE", "R"), "pitch": ("RATE", "P"), "yaw": ("RATE", "Y")},
    y_scale=DEG,
    angle={"roll": ("ATT", "Roll"), "pitch": ("ATT", "Pitch"), "yaw": ("ATT", "Yaw")},
    ref_angle={"roll": ("ATT", "DesRoll"), "pitch": ("ATT", "DesPitch")},
    ref_rate={"roll": ("RATE", "RDes"), "pitch": ("RATE", "PDes"), "yaw": ("RATE", "YDes")},
    truth={},
    excitation=("SIDD", "Targ"),
    excitation_axis=None,
    exc_scale={"angle": DEG, "rate": DEG, "output": 1.0},
    faster={"ATT": "ANG"},
)

_RATE = {"roll": ("ROut", "R", "RDes"), "pitch": ("POut", "P", "PDes"),
         "yaw": ("YOut", "Y", "YDes")}  # fmt: skip
_PID = {"roll": "PIDR", "pitch": "PIDP", "yaw": "PIDY"}
_SIDD = {"roll": "Gx", "pitch": "Gy", "yaw": "Gz"}


def log_rate_model_signals(log, axis: str):
    """The rate model's input and output of ``axis`` in a DataFlash log
    (:class:`hexagcs.logfiles.signals.SignalChoice`; see that module for the order of
    preference), None when the log has none of them."""
    from hexagcs.logfiles.signals import Signal, SignalChoice, has_fields, median_rate

    out_f, rate_f, _ = _RATE[axis]
    pid = _PID[axis]
    pid_terms = tuple(f for f in ("P", "I", "D", "FF") if has_fields(log, pid, f))
    if len(pid_terms) >= 3 and has_fields(log, pid, "Act"):
        if not has_fields(log, "RATE", out_f) or median_rate(log, pid) >= 2 * median_rate(
            log, "RATE"
        ):
            return SignalChoice(axis, Signal(pid, pid_terms), Signal(pid, ("Act",)), False,
                                f"{pid} logged faster than RATE: its P+I+D+FF terms are the "
                                "rate controller's output")  # fmt: skip
    if has_fields(log, "RATE", out_f, rate_f):
        return SignalChoice(axis, Signal("RATE", (out_f,)), Signal("RATE", (rate_f,)), False,
                            "the rate controller's output and the measured rate (RATE)")  # fmt: skip
    if has_fields(log, "RATE", out_f) and has_fields(log, "SIDD", _SIDD[axis]):
        return SignalChoice(axis, Signal("RATE", (out_f,)), Signal("SIDD", (_SIDD[axis],)),
                            False, "RATE without the rate: the SYSTEMID gyro (SIDD)")  # fmt: skip
    return None
