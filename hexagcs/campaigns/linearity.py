"""Will a mission's manoeuvres keep the rate controller out of saturation? Asked before flight.

A linear model fits what the vehicle did only while the loop was linear: with the
Table 4.1 gains the thesis's 15° chirps hold the virtual control at its limit a fifth of
the time. Before a campaign flies, :func:`check_amplitudes` predicts each manoeuvre's
virtual control from the closed loop (the onboard controller from the vehicle's
parameters, :func:`hexagcs.autopilots.hexa_sitl.controller.hexa_sitl_loop`, around the plant: the
vehicle's exact hover dynamics from its parameters, or the model of a previous run),
u = R/(1 + G·F)·r, with the manoeuvre's own signal (noise, doublet steps and all), and
compares its peak with :data:`LINEAR_SHARE` of ``ATC_OUT_MAX``. For roll and pitch it
also predicts how far the attitude strays from its command, averaged as the vehicle's
guard averages it (``SID_ANG_ERR``: hexa-sitl stops an excitation beyond it; a 16 %
output chirp from 0.1 Hz strays 12°, and was stopped after 5 s), against
:data:`ANGLE_SHARE` of that limit. The result says the largest amplitude that stays
within both (the response is linear in the amplitude).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal as sps

from hexagcs.autopilots.base import Profile
from hexagcs.campaigns.manoeuvres import signal as man_signal
from hexagcs.campaigns.manoeuvres import to_si
from hexagcs.campaigns.mission import Manoeuvre, Mission

#: The share of the controller-output limit a manoeuvre may use: the rest is for the
#: disturbances, the position hold and what the prediction's plant does not know. Above
#: about 90 % of the rotor range a hexa-sitl rotor also clips at its PWM limit.
LINEAR_SHARE = 0.5
#: The share of SID_ANG_ERR the averaged attitude error may reach.
ANGLE_SHARE = 0.6
UNITS = {"angle": "°", "rate": "°/s", "output": " %"}


@dataclass(frozen=True)
class AmplitudeCheck:
    """One manoeuvre's predicted virtual control against the linear budget.

    Attributes
    ----------
    manoeuvre, axis, input
        Which manoeuvre.
    amplitude
        Its amplitude (deg, deg/s or %).
    peak_pct
        The predicted largest |virtual control| (% of the rotor range).
    limit_pct
        :data:`LINEAR_SHARE` of ``ATC_OUT_MAX``.
    linear_amplitude
        The largest amplitude whose peak stays within ``limit_pct`` (and the attitude
        within ``angle_limit_deg``).
    angle_err_deg, angle_limit_deg
        Roll and pitch: the predicted largest attitude error from the command, averaged as
        the vehicle's guard does, and :data:`ANGLE_SHARE` of ``SID_ANG_ERR`` (0 for yaw
        and without a guard).
    """

    manoeuvre: str
    axis: str
    input: str
    amplitude: float
    peak_pct: float
    limit_pct: float
    linear_amplitude: float
    angle_err_deg: float = 0.0
    angle_limit_deg: float = 0.0

    @property
    def ok(self) -> bool:
        return self.peak_pct <= self.limit_pct and self.angle_ok

    @property
    def angle_ok(self) -> bool:
        return not self.angle_limit_deg or self.angle_err_deg <= self.angle_limit_deg

    def text(self) -> str:
        unit = UNITS[self.input]
        head = (f"{self.manoeuvre}: predicted virtual control peak {self.peak_pct:.0f} % "
                f"(linear budget {self.limit_pct:.0f} %)")  # fmt: skip
        if self.angle_limit_deg:
            head += (f", attitude error {self.angle_err_deg:.1f}° (budget "
                     f"{self.angle_limit_deg:.1f}° of SID_ANG_ERR)")  # fmt: skip
        if self.ok:
            return head
        if self.peak_pct <= self.limit_pct:
            return (f"{head}: the vehicle may stop it as the attitude strays; an amplitude of "
                    f"{self.linear_amplitude:.3g}{unit} instead of {self.amplitude:g}{unit}, "
                    "or a higher start frequency, stays within it")  # fmt: skip
        sat = " and would saturate it" if self.peak_pct >= 2 * self.limit_pct else ""
        return (f"{head}: it leaves the {self.axis} loop's linear range{sat}; an amplitude "
                f"of {self.linear_amplitude:.3g}{unit} instead of {self.amplitude:g}{unit} "
                "stays within it"
                + ("" if self.input == "output" else
                   " (or excite at the controller output, input = \"output\", where the "
                   "derivative does not amplify the excitation's fast part)"))  # fmt: skip

    def as_dict(self) -> dict:
        return {**asdict(self), "ok": self.ok}


def closed_loop_control(loop, plant) -> tuple[np.ndarray, np.ndarray]:
    """u per unit of excitation, R/(1 + G·F), as a discrete filter (b, a) at the loop rate.

    ``plant``: a continuous model (``num``, ``den``, ``delay``), discretised with the hold.
    """
    from hexagcs.ident.d2c import c2d_zoh

    b, f = c2d_zoh(plant.num, plant.den, plant.delay, loop.ts)
    rn, rd = np.asarray(loop.r_num), np.asarray(loop.r_den)
    yn, yd = np.asarray(loop.y_num), np.asarray(loop.y_den)
    fy = np.convolve(f, yd)
    by = np.convolve(b, yn)
    n = max(fy.size, by.size)
    char = np.pad(fy, (0, n - fy.size)) + np.pad(by, (0, n - by.size))
    return np.convolve(np.convolve(rn, f), yd), np.convolve(rd, char)


def _closed_loop_rate(loop, plant) -> tuple[np.ndarray, np.ndarray]:
    """y per unit of excitation, G·R/(1 + G·F) = B·R_n·F_d/(R_d·(A·F_d + B·F_n)), as a
    discrete filter at the loop rate (the plant's own poles cancel: an unstable one must
    not be put back)."""
    from hexagcs.ident.d2c import c2d_zoh

    b, f = c2d_zoh(plant.num, plant.den, plant.delay, loop.ts)
    _, den = closed_loop_control(loop, plant)
    num = np.convolve(np.convolve(np.asarray(loop.r_num), b), np.asarray(loop.y_den))
    return num, den


def _signal(m: Manoeuvre, ts: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(np.ceil(m.length_s / ts)) + int(2.0 / ts)) * ts
    r = np.where(t < m.length_s, to_si(m, man_signal(m, t, np.random.default_rng(seed))), 0.0)
    return t, r


def predicted_peak(m: Manoeuvre, loop, plant, seed: int = 0) -> float:
    """The predicted largest |virtual control| (%) of manoeuvre ``m`` flown in ``loop``.

    A chirp or multisine reaches, at some moment, each frequency of its band at its full
    amplitude: the peak is the amplitude times the largest |R/(1 + G·F)| over the band,
    times 1 + 3·noise for its noise. A doublet or step is simulated through the discrete
    closed loop (its steps kick the derivative). Hovering without the position hold, the
    linearised loop has a slow unstable pendulum mode (blade flapping): over a 300 s record
    a simulation would grow without bound, over a doublet it does not.
    """
    amp = float(to_si(m, m.amplitude))
    if m.signal in ("chirp", "multisine"):
        w = 2 * np.pi * np.geomspace(m.f_start_hz, m.f_stop_hz, 400)
        ur = loop.from_r(w) / (1.0 + plant.freqresp(w) * loop.from_y(w))
        return float(amp * np.max(np.abs(ur)) * (1.0 + 3.0 * m.noise))
    _, r = _signal(m, loop.ts, seed)
    num, den = closed_loop_control(loop, plant)
    return float(np.max(np.abs(sps.lfilter(num, den, r))))


def predicted_angle_error(m: Manoeuvre, loop, plant, seed: int = 0) -> float:
    """The largest attitude error from the command (rad), averaged over ``ANG_ERR_TAU_S``
    as the vehicle's guard averages it (roll and pitch: θ = ∫y, the error is the angle
    command's part of r minus θ)."""
    from sitl.flight.excitation import ANG_ERR_TAU_S

    amp = float(to_si(m, m.amplitude))
    cmd = 1.0 if m.input == "angle" else 0.0
    if m.signal in ("chirp", "multisine"):
        w = 2 * np.pi * np.geomspace(m.f_start_hz, m.f_stop_hz, 400)
        g = plant.freqresp(w)
        yr = g * loop.from_r(w) / (1.0 + g * loop.from_y(w))
        err = (cmd - yr / (1j * w)) / (1.0 + 1j * w * ANG_ERR_TAU_S)
        return float(amp * np.max(np.abs(err)) * (1.0 + 3.0 * m.noise))
    _, r = _signal(m, loop.ts, seed)
    num, den = _closed_loop_rate(loop, plant)
    theta = np.cumsum(sps.lfilter(num, den, r)) * loop.ts
    k = loop.ts / ANG_ERR_TAU_S
    avg = sps.lfilter([k], [1.0, k - 1.0], cmd * r - theta)
    return float(np.max(np.abs(avg)))


def vehicle_plants(params: Mapping[str, float]) -> dict:
    """hexa-sitl's exact hover dynamics per axis for these parameters (the truth)."""
    from hexagcs.ident.model import ContinuousModel
    from sitl.headless import merged_params
    from sitl.model.linearize import truth_summary
    from sitl.params import registry

    known = {p.name for p in registry()}
    full = merged_params({k: v for k, v in params.items() if k in known})
    return {
        ax: ContinuousModel(np.array(tr["num"]), np.array(tr["den"]), tr["delay"])
        for ax, tr in truth_summary(full).items()
    }


def check_amplitudes(
    mission: Mission, params: Mapping[str, float], profile: Profile, plants: Mapping | None = None
) -> list[AmplitudeCheck]:
    """Each roll, pitch and yaw manoeuvre's predicted peak virtual control.

    ``params`` are the vehicle's (hexa-sitl's defaults with the mission's
    ``[mission.params]`` for a local vehicle); ``profile`` its autopilot's, whose loop
    model gives the controller around the plant (``LoopModel.known_loop``; none: nothing
    is predicted); ``plants`` the model per axis to predict with (default: the exact
    dynamics those parameters give).
    """
    known = profile.loop_model()
    if known is None:
        return []
    full = {**dict(params), **dict(mission.params), "SID_POSHOLD": 0.0}
    plants = dict(plants) if plants is not None else vehicle_plants(full)
    limit = LINEAR_SHARE * float(full.get("ATC_OUT_MAX", 100.0))
    guard = float(full.get("SID_ANG_ERR", 0.0))
    out = []
    for m in mission.manoeuvres:
        if m.axis not in plants:
            continue  # thrust: no rate model
        loop = known.known_loop(full, m.axis, m.input)
        if loop is None:
            continue  # a controller hexagcs does not model around the plant
        peak = predicted_peak(m, loop, plants[m.axis], seed=mission.seed)
        scale = limit / peak if peak > 0 else np.inf
        err = lim_deg = 0.0
        if m.axis != "yaw" and guard > 0:
            err = float(np.degrees(predicted_angle_error(m, loop, plants[m.axis], mission.seed)))
            lim_deg = ANGLE_SHARE * guard
            scale = min(scale, lim_deg / err if err > 0 else np.inf)
        lin = m.amplitude * scale
        out.append(AmplitudeCheck(m.name, m.axis, m.input, m.amplitude, peak, limit,
                                  float(f"{lin:.2g}") if lin < m.amplitude else m.amplitude,
                                  err, lim_deg))  # fmt: skip
    return out
