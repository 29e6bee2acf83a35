"""What hexa-sitl logs and how its System ID mode numbers its excitations: the one table
of its ``SID_AXIS`` and ``SID_SIGNAL`` codes on the ground side (the vehicle's own is
:mod:`sitl.flight.excitation`)."""

from __future__ import annotations

from hexagcs.autopilots.base import LogSignals

#: SID_AXIS of (axis, input): yaw's angle input is its rate (the thesis's yaw experiment).
SID_AXES = {
    ("roll", "angle"): 1,
    ("pitch", "angle"): 2,
    ("yaw", "rate"): 3,
    ("roll", "rate"): 7,
    ("pitch", "rate"): 8,
    ("roll", "output"): 10,
    ("pitch", "output"): 11,
    ("yaw", "output"): 12,
    ("thrust", "output"): 13,
}
SID_SIGNALS = {"chirp": 0, "doublet": 1, "step": 2, "multisine": 3}


#: hexa-sitl's log: virtual controls VCTL (%), IMU gyro (rad/s), its true rates SIMT.
HEXA_SITL_SIGNALS = LogSignals(
    u={
        a: ("VCTL", f)
        for a, f in (("roll", "Up"), ("pitch", "Uq"), ("yaw", "Ur"), ("thrust", "Uw"))
    },
    u_unit="%",
    y={
        "roll": ("IMU", "GyrX"),
        "pitch": ("IMU", "GyrY"),
        "yaw": ("IMU", "GyrZ"),
        "thrust": ("IMU", "AccZ"),
    },  # fmt: skip
    y_scale=1.0,
    angle={"roll": ("ATT", "Roll"), "pitch": ("ATT", "Pitch"), "yaw": ("ATT", "Yaw")},
    ref_angle={"roll": ("ATT", "DesRoll"), "pitch": ("ATT", "DesPitch"), "yaw": ("ATT", "DesYaw")},
    ref_rate={"roll": ("RATE", "RDes"), "pitch": ("RATE", "PDes"), "yaw": ("RATE", "YDes")},
    truth={"roll": ("SIMT", "P"), "pitch": ("SIMT", "Q"), "yaw": ("SIMT", "R")},
    motors=("RCOU", tuple(f"C{i}" for i in range(1, 9))),
    sid_axes=SID_AXES,
)
