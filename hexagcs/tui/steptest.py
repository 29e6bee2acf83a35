"""A rate step flown from the tuning screen, read from a stretch of the onboard log.

The flight is ``hexagcs verify``'s rate step (:func:`hexagcs.tune.autotune.verification_mission`
without the doublet), flown by the campaign runner on the UI's vehicle
(:func:`hexagcs.tui.campaignrun.fly_on_connected_vehicle`) with its abort bounds, but
without downloading the log. Only the step's stretch of the newest log is fetched
(:func:`fetch_stretch`): the head for its FMT records, the last kilobyte for its last
time, and the bytes from shortly before the step to shortly after it (the landing that
follows is most of the log), joined into a valid log
(:func:`hexagcs.logfiles.dataflash.stitch`). Its dataset is cut at the vehicle's loop rate
(:func:`hexagcs.campaigns.datasets.write_datasets`) and measured as the verification
measures its steps (:func:`hexagcs.tune.autotune.step_from_dataset`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hexagcs.errors import HexaError, NoVehicleError
from hexagcs.logfiles import dataflash

if TYPE_CHECKING:
    from hexagcs.campaigns.runner import Progress
    from hexagcs.logs import LogEntry, Logs
    from hexagcs.tui.app import HexaApp

#: Bytes of the log's start fetched for its FMT records (doubled while a message the
#: step needs has no format in what was fetched).
HEAD_BYTES = 16384
#: Log kept before the step starts (s): the step is measured from the rate just before it.
BEFORE_STEP_S = 1.0
#: Log kept after the step ends (s).
AFTER_STEP_S = 0.5
#: Bytes of the log's end fetched for its last time.
END_BYTES = 1024
#: Log time (s) fetched beyond either end of the stretch the times foretell.
SPARE_S = 0.5


class StepTestError(HexaError):
    """The step flew but its stretch of the log held nothing to measure."""


@dataclass
class StepTest:
    """One rate step as flown and logged.

    ``t`` (s from the step's start), ``y`` (measured rate) and ``ref`` (its set-point),
    rad/s at the dataset's rate (the loop rate); ``metrics`` as
    :func:`~hexagcs.tune.autotune.step_from_dataset` gives them (rise_s, overshoot_pct,
    settling_s, peak_s, log_gap_s). ``wall_s``: from the start of the flight to the
    measured step, of which ``flight_wall_s`` the flight (take-off to disarmed) and
    ``fetch_s`` the fetch of the log's stretch.
    """

    axis: str
    t: np.ndarray
    y: np.ndarray
    ref: np.ndarray
    metrics: dict[str, float]
    rate_hz: float
    fetched_bytes: int
    log_bytes: int
    fetch_s: float
    log_path: Path
    dataset: Path
    window_us: tuple[int, int]
    wall_s: float = 0.0
    flight_wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


async def fetch_stretch(
    logs: Logs, entry: LogEntry, since_s: float, until_s: float, needs: tuple[str, ...] = ()
) -> tuple[bytes, int]:
    """The records of log ``entry`` from ``since_s`` to ``until_s`` (log time, s) with the
    formats of its start, as a valid DataFlash log, and the bytes fetched for it.

    The head (:data:`HEAD_BYTES`) gives the formats and the log's first time, its last
    :data:`END_BYTES` its last time: a log written at a steady rate holds the stretch
    about where the times foretell, with :data:`SPARE_S` either side. A stretch that
    starts too late or ends too early is extended that way, twice as far each time.
    ``needs``: messages whose FMT must be in the result (the head is fetched further
    until they are).
    """
    size = entry.size
    head_end = min(HEAD_BYTES, size)
    head = await logs.fetch_range(entry, 0, head_end)
    end = await logs.fetch_range(entry, max(size - END_BYTES, head_end), size)
    fetched = len(head) + len(end)
    _, t_first, _ = dataflash.stitch(b"", head)
    _, _, t_last = dataflash.stitch(head, end)
    if not (math.isfinite(t_first) and math.isfinite(t_last)) or t_last <= t_first:
        t_first, t_last, per_s = since_s, until_s, float(size)  # no clue: all of it
    else:
        per_s = (size - head_end) / (t_last - t_first)
    step = max(int(SPARE_S * per_s), 1)

    def offset(t: float) -> int:
        return min(max(int(head_end + (t - t_first) * per_s), head_end), size)

    lo, hi = max(offset(since_s) - step, head_end), min(offset(until_s) + step, size)
    mid = await logs.fetch_range(entry, lo, hi)
    fetched += hi - lo
    while True:
        log, t0, t1 = dataflash.stitch(head, mid)
        missing = [m for m in needs if m not in dataflash.format_names(log)]
        if missing and head_end < lo:
            grown = min(2 * head_end, lo)
            head += await logs.fetch_range(entry, head_end, grown)
            fetched += grown - head_end
            head_end = grown
        elif t0 > since_s and lo > head_end:
            earlier = max(lo - step, head_end)
            mid = await logs.fetch_range(entry, earlier, lo) + mid
            fetched += lo - earlier
            lo = earlier
        elif t1 < until_s and hi < size:
            later = min(hi + step, size)
            mid += await logs.fetch_range(entry, hi, later)
            fetched += later - hi
            hi = later
        else:
            return log, fetched
        step *= 2


async def newest_log(vehicle: Any) -> LogEntry:
    """The vehicle's newest log, once it stopped growing where the autopilot writes on
    after disarming (its profile's ``log_settle_s``)."""
    settle = vehicle.profile.log_settle_s
    if settle > 0:
        return await vehicle.logs.settled(None, settle)
    entries = await vehicle.logs.list()
    if not entries:
        raise NoVehicleError("the vehicle has no log")
    return max(entries, key=lambda e: e.id)


async def measure_stretch(
    vehicle: Any, manifest: dict[str, Any], mission: Any, axis: str, out_dir: Path
) -> StepTest:
    """Fetch the step's stretch of the newest log (:func:`fetch_stretch`), cut the step's
    dataset at the loop rate and measure it; the campaign's ``manifest`` holds the step's
    window and the vehicle's parameters."""
    from hexagcs.campaigns.datasets import Window, write_datasets
    from hexagcs.tune.autotune import step_from_dataset

    profile = vehicle.profile
    flight = manifest["flights"][-1]
    win = next(w for w in flight["windows"] if w["manoeuvre"] == f"{axis}_step_up")
    man = next(m for m in mission.manoeuvres if m.name == win["manoeuvre"])
    params = manifest.get("parameters", {})
    # one sample per loop run; a mission's dataset rate goes up to 400 Hz
    rate_hz = min(profile.tuning_loop(params).rate_hz, 400.0)
    mission = dataclasses.replace(mission, rate_hz=rate_hz)
    signals = profile.log_signals()
    t0 = time.monotonic()
    entry = await newest_log(vehicle)
    log, fetched = await fetch_stretch(
        vehicle.logs,
        entry,
        win["start_us"] * 1e-6 - BEFORE_STEP_S,
        win["end_us"] * 1e-6 + AFTER_STEP_S,
        tuple(m for m in signals.messages() if m != "MODE"),
    )
    fetch_s = time.monotonic() - t0
    path = out_dir / "stretch.bin"
    path.write_bytes(log)
    window = Window(man, int(win["start_us"]), int(win["end_us"]))
    write_datasets(
        path, [window], mission, out_dir / "datasets", profile.output_limit(params), signals
    )
    dataset = out_dir / "datasets" / f"{man.name}.npz"
    if not dataset.exists():
        raise StepTestError(f"{axis}: the log's stretch held no record of the step")
    metrics = step_from_dataset(dataset)
    z = np.load(dataset)
    t = z["t"]
    return StepTest(
        axis=axis, t=t, y=z["y"], ref=z["ref"], metrics=metrics, rate_hz=rate_hz,
        fetched_bytes=fetched, log_bytes=entry.size, fetch_s=fetch_s, log_path=path,
        dataset=dataset, window_us=(int(win["start_us"]), int(win["end_us"])),
    )  # fmt: skip


async def fly_step(
    app: HexaApp,
    axis: str,
    out_dir: Path,
    progress: Callable[[Progress], None] | None = None,
) -> StepTest:
    """Fly ``hexagcs verify``'s rate step on ``axis`` of the UI's vehicle, from a hover in
    the autopilot's rate mode as its profile flies it, and measure it from the end of the
    log (:func:`measure_stretch`)."""
    from hexagcs.tui.campaignrun import fly_on_connected_vehicle
    from hexagcs.tune.autotune import verification_mission

    vehicle = app.vehicle
    if vehicle is None:
        raise NoVehicleError("no vehicle connected")
    wall0 = time.monotonic()
    mission = verification_mission([axis], vehicle.profile, doublets=False)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = await fly_on_connected_vehicle(app, mission, out_dir, progress, download_log=False)
    flown = time.monotonic()
    step = await measure_stretch(app.vehicle, result.manifest, mission, axis, out_dir)
    step.wall_s = time.monotonic() - wall0
    step.flight_wall_s = flown - wall0
    return step
