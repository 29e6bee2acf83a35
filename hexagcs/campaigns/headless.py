"""A mission's manoeuvres flown in the headless simulator, cut into a campaign directory.

What ``hexagcs campaign run`` against a local ``hexa-sitl`` gives, without the take-off,
the landing and MAVLink: the vehicle starts in trimmed hover at the mission's height, with
the mission's parameters and seed, holds its position as the onboard System ID mode does
(``SID_POSHOLD``), and flies the manoeuvres one after the other, ``gap_s`` apart. The
onboard log is cut into the same datasets, and the manifest carries the vehicle's
parameters and the truth, so that ``read_campaign`` and ``hexagcs ident`` read it as they
read a flown campaign. Far faster than real time (the thesis's 990 s campaign flies in a
few seconds): for benchmarks and tests of identification fidelity.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hexagcs.autopilots import local_vehicle
from hexagcs.campaigns.datasets import Window, write_datasets
from hexagcs.campaigns.manoeuvres import signal as man_signal
from hexagcs.campaigns.manoeuvres import to_si
from hexagcs.campaigns.mission import Mission, MissionError
from sitl.fileio import atomic_write_text

#: The vehicle a headless campaign flies: hexa-sitl's flight software, in this process.
LOCAL = local_vehicle()

#: Hover before the first manoeuvre (s): the position hold settles.
LEAD_S = 1.0


def fly_headless(mission: Mission, out_dir: Path, seed: int | None = None) -> Path:
    """Fly ``mission``'s manoeuvres headless and write ``out_dir`` as a campaign directory.

    ``seed`` overrides the mission's (the vehicle's sensor noise and the excitation
    noise). Returns ``out_dir``.
    """
    from sitl.headless import Scenario, merged_params, run_scenario
    from sitl.model.linearize import truth_summary

    if any(m.point for m in mission.manoeuvres):
        raise MissionError(
            f"{mission.source}: its operating points ([mission.points]) are set in flight; "
            "fly it with campaign run on a hexa-sitl, the headless run keeps one"
        )
    seed = mission.seed if seed is None else int(seed)
    starts, t = {}, LEAD_S
    for m in mission.manoeuvres:
        starts[m.name] = t
        t += m.length_s + mission.gap_s
    rng_seed = np.random.SeedSequence(seed).spawn(len(mission.manoeuvres))

    stops: dict[str, float] = {}

    def excitation(tt: np.ndarray):
        v, ax = np.zeros(tt.size), np.zeros(tt.size, dtype=int)
        for m, ss in zip(mission.manoeuvres, rng_seed, strict=True):
            on = (tt >= starts[m.name]) & (tt < starts[m.name] + stops.get(m.name, m.length_s))
            rng = np.random.default_rng(ss)
            v[on] = to_si(m, man_signal(m, tt[on] - starts[m.name], rng))
            ax[on] = m.sid_axis
        return v, ax

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / "flight1.bin"
    params = dict(mission.params)
    # the onboard System ID mode's position hold, at its gain scale, as the vehicle flies it
    params.setdefault("SID_POSHOLD", 1.0 if mission.position_hold else 0.0)
    hold = merged_params(params)
    poshold = float(hold["SID_POS_SCALE"]) if hold["SID_POSHOLD"] else 0.0
    scenario = Scenario(
        duration=t, start_altitude=mission.altitude_m, excitation=excitation,
        log_path=log, params=params, seed=seed, poshold=poshold,
    )  # fmt: skip
    res = run_scenario(scenario)
    events, found = _guard_events(res, mission, starts)
    if found:
        # Flown again with the excitation stopped where the vehicle would have stopped it
        # (it then hovers until the next manoeuvre): the datasets hold what a flown
        # campaign's would.
        stops.update(found)
        res = run_scenario(scenario)
    windows = [
        Window(m, int((starts[m.name] - 0.5) * 1e6), int((starts[m.name] + m.length_s + 0.5) * 1e6))
        for m in mission.manoeuvres
    ]
    full = merged_params(params)
    datasets = write_datasets(log, windows, mission, out_dir / "datasets",
                              float(full["ATC_OUT_MAX"]), LOCAL.log_signals())  # fmt: skip
    manifest = {
        "format": "hexagcs-campaign",
        "status": "complete",
        "mission": {"name": mission.name, "source": str(mission.source)},
        "seed": seed,
        "headless": True,
        "autopilot": {"profile": LOCAL.key, "label": f"{LOCAL.name} (headless)"},
        "parameters": {k: float(v) for k, v in res.params.items()},
        "truth": truth_summary(res.params),
        "datasets": datasets,
        "events": events,
    }
    atomic_write_text(out_dir / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    return out_dir


def _guard_events(
    res, mission: Mission, starts: dict[str, float]
) -> tuple[list[str], dict[str, float]]:
    """Where hexa-sitl's excitation guard (SID_ANG_ERR) would have stopped a manoeuvre.

    The headless run flies every manoeuvre to its end; the vehicle stops one whose roll or
    pitch, averaged over ANG_ERR_TAU_S, strays beyond SID_ANG_ERR from its command. Returns
    the manifest's events, said as the runner says a cut, and the time into each such
    manoeuvre where the vehicle would have stopped it (s): its dataset ends there, so that
    it holds what a flown campaign's would.
    """
    from scipy.signal import lfilter

    from sitl.flight.excitation import ANG_ERR_TAU_S

    limit = np.radians(res.params["SID_ANG_ERR"])
    if limit <= 0:
        return [], {}
    k = (1.0 / res.control_hz) / ANG_ERR_TAU_S
    out, stops = [], {}
    for m in mission.manoeuvres:
        if m.axis not in ("roll", "pitch"):
            continue
        on = (res.t >= starts[m.name]) & (res.t < starts[m.name] + m.length_s)
        cmd, meas = (("roll_cmd", "roll"), ("pitch_cmd", "pitch"))[m.axis == "pitch"]
        avg = lfilter([k], [1.0, k - 1.0], res[cmd][on] - res[meas][on])
        over = np.flatnonzero(np.abs(avg) > limit)
        if over.size:
            stops[m.name] = over[0] / res.control_hz
            out.append(
                f"{m.name}: the vehicle would have stopped it after {stops[m.name]:.0f} s "
                f"of {m.length_s:g} s ({m.axis} {np.degrees(abs(avg[over[0]])):.0f} deg from its "
                f"command, SID_ANG_ERR {res.params['SID_ANG_ERR']:g}); its dataset ends there"
            )
    return out, stops
