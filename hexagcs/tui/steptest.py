"""A rate step or doublet flown from the tuning screen, read from a stretch of the
onboard log.

The flight is ``hexagcs verify``'s rate step or rate doublet
(:func:`hexagcs.tune.autotune.verification_mission`), flown by the campaign runner over
the UI's own connection with its abort bounds, but without downloading the log. From the
ground (:func:`hexagcs.tui.campaignrun.fly_on_connected_vehicle`) it takes off, flies
the manoeuvre and lands. From a hover the UI holds (armed in one of the profile's
``hover_modes``: :class:`HoverFlight`) it flies the manoeuvre from there and stays in the
air where the autopilot serves the log it is writing while armed
(``log_served_armed``); elsewhere it lands before the log is read.

Only the manoeuvre's stretch of the newest log is fetched (:func:`fetch_stretch`): the
head for its FMT records, the last kilobyte for its last time, and the bytes from
shortly before the manoeuvre to shortly after it, joined into a valid log
(:func:`hexagcs.logfiles.dataflash.stitch`). Its dataset is cut at the vehicle's loop
rate (:func:`hexagcs.campaigns.datasets.write_datasets`) and measured as the
verification measures its steps (:func:`hexagcs.tune.autotune.step_from_dataset`; a
doublet's first pulse as a step, and its peak over the amplitude).
"""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hexagcs.campaigns.pilot import PILOT_RATE_HZ, SETTLED_CLIMB
from hexagcs.campaigns.runner import KEEPALIVE_HZ, SETTLE_MAX_S, CampaignAborted, Runner
from hexagcs.errors import HexaError, NoVehicleError, UnsupportedError
from hexagcs.logfiles import dataflash

if TYPE_CHECKING:
    from hexagcs.campaigns.mission import Mission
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
#: Records of a message a probe looking for its FMT spans (:meth:`FormatSearch.find`),
#: within these bytes.
PROBE_RECORDS = 8
PROBE_MIN, PROBE_MAX = 1024, 16384
#: Headers of one type in some bytes that make it a type whose FMT is looked for: at
#: least this many, and one per this many bytes.
RECURRING = 2
DENSE_BYTES = 4096
#: Bytes read either side of an FMT found, for the formats written with it.
NEAR_BYTES = 8192
#: Log time (s) fetched beyond either end of the stretch the times foretell.
SPARE_S = 0.5
#: What ``t`` and ``b`` fly: the verification's manoeuvre of that signal.
KINDS = {"step": "step_up", "doublet": "doublet"}


class StepTestError(HexaError):
    """The step flew but its stretch of the log held nothing to measure."""


@dataclass
class StepTest:
    """One rate step (or doublet: ``kind``) as flown and logged.

    ``t`` (s from the step's start), ``y`` (measured rate) and ``ref`` (its set-point),
    rad/s at the dataset's rate (the loop rate); ``metrics`` as
    :func:`~hexagcs.tune.autotune.step_from_dataset` gives them (rise_s, overshoot_pct,
    settling_s, peak_s, log_gap_s). ``wall_s``: from the start of the flight to the
    measured step, of which ``flight_wall_s`` the flight (take-off to disarmed) and
    ``fetch_s`` the fetch of the log's stretch, after ``log_wait_s`` spent finding the
    log (it stopped growing, where the profile waits for that); ``from_hover``: flown from a hover,
    without a take-off (and, where the log is served while armed, without a landing).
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
    kind: str = "step"
    from_hover: bool = False
    log_wait_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


async def fetch_stretch(
    logs: Logs, entry: LogEntry, since_s: float, until_s: float, needs: tuple[str, ...] = ()
) -> tuple[bytes, int]:
    """The records of log ``entry`` from ``since_s`` to ``until_s`` (log time, s) with the
    formats of its start, as a valid DataFlash log, and the bytes fetched for it.

    The head (:data:`HEAD_BYTES`) gives the formats and the log's first time, its last
    :data:`END_BYTES` its last time. The stretch is looked for where those times put it,
    with :data:`SPARE_S` of log either side; every fetch adds its first and last times to
    what is known of where each time lies, so that a log written at an unsteady rate
    (ArduCopter logs slowly until it arms) is found in a few fetches: a stretch that
    starts too late or ends too early is extended by what the log around it foretells,
    and one that missed altogether is fetched again where the times now put it.

    An autopilot that writes a message's FMT only before its first record (ArduPilot,
    whose messages of dynamic ids get theirs tens of kilobytes into the log) leaves
    formats out of the head, and bytes full of records of undefined types read as
    nothing. The FMT of every type that recurs in the end or the stretch and that no FMT
    fetched defines is looked for (:class:`FormatSearch`) and joins the head's; the
    times of the search's probes say where the stretch lies before it is fetched. ``needs``:
    messages whose FMT must be in the result where the stretch holds their records; only
    where the search found no FMT for a type of the stretch, while a need has none, is
    the head fetched further, doubling.
    """
    size = entry.size
    head_end = min(HEAD_BYTES, size)
    head = await logs.fetch_range(entry, 0, head_end)
    end_at = max(size - END_BYTES, head_end)
    end = await logs.fetch_range(entry, end_at, size)
    search = FormatSearch(logs, entry, head)
    await search.define(end, head_end, end_at)
    fetched = len(head) + len(end)
    stitch = functools.partial(asyncio.to_thread, dataflash.stitch)  # off the event loop
    _, t_first, _ = await stitch(b"", head)
    _, _, t_last = await stitch(search.described(), end)
    if not (math.isfinite(t_first) and math.isfinite(t_last)) or t_last <= t_first:
        t_first, t_last = since_s, until_s  # no clue: all of it
    known = [(head_end, t_first), (size, t_last)]  # (offset, log time) pairs
    # The search's probes say where their times lie too, now that their formats are known.
    for at, data in search.probes:
        _, p0, p1 = await stitch(search.described(), data)
        if math.isfinite(p0) and math.isfinite(p1):
            known += [(at, p0), (at + len(data), p1)]

    def offset(t: float) -> int:
        pts = sorted(known)
        times = np.maximum.accumulate([p[1] for p in pts])
        return int(np.interp(t, times, [p[0] for p in pts]))

    def spare(t: float) -> int:
        """Bytes of :data:`SPARE_S` of log around time ``t``, as far as it is known."""
        return max(offset(t + SPARE_S / 2) - offset(t - SPARE_S / 2), END_BYTES)

    lo = max(offset(since_s) - spare(since_s), head_end)
    hi = min(offset(until_s) + spare(until_s), size)
    mid = await logs.fetch_range(entry, lo, hi)
    fetched += hi - lo
    while True:
        undefined = await search.define(mid, head_end, lo)
        log, t0, t1 = await stitch(search.described(), mid)
        missing = [m for m in needs if m not in dataflash.format_names(log)]
        if missing and undefined and head_end < lo:
            # The search missed a format: the head further, as far as it takes.
            grown = min(2 * head_end, lo)
            head += await logs.fetch_range(entry, head_end, grown)
            fetched += grown - head_end
            head_end = grown
            search.head = head
            continue
        if math.isfinite(t0) and math.isfinite(t1):
            known += [(lo, t0), (hi, t1)]
        if (t0 > until_s and lo > head_end) or (t1 < since_s and hi < size):
            # Missed altogether: where the times now put it.
            lo = min(
                max(offset(since_s) - spare(since_s), head_end), lo - 1 if t0 > until_s else size
            )
            hi = max(min(offset(until_s) + spare(until_s), size), lo + 1)
            mid = await logs.fetch_range(entry, lo, hi)
            fetched += hi - lo
        elif t0 > since_s and lo > head_end:
            earlier = min(max(offset(since_s) - spare(since_s), head_end), lo - END_BYTES)
            earlier = max(earlier, head_end)
            mid = await logs.fetch_range(entry, earlier, lo) + mid
            fetched += lo - earlier
            lo = earlier
        elif t1 < until_s and hi < size:
            later = min(max(offset(until_s) + spare(until_s), hi + END_BYTES), size)
            mid += await logs.fetch_range(entry, hi, later)
            fetched += later - hi
            hi = later
        else:
            return log, fetched + search.fetched


class FormatSearch:
    """The FMT records of a log that its head lacks, found in a few small fetches.

    ``head``: the log's first bytes. :meth:`define` looks for the FMT of every type that
    recurs in some bytes of the log and that nothing found so far defines; the records
    found join the head's in :meth:`described`. ``fetched``: the bytes it fetched.
    """

    def __init__(self, logs: Logs, entry: LogEntry, head: bytes) -> None:
        self.logs, self.entry, self.head = logs, entry, head
        self.formats = b""  # FMT records found after the head
        self.searched: set[int] = set()
        self.fetched = 0
        self.probes: list[tuple[int, bytes]] = []  # (offset, bytes) of every probe
        self._cut = (-1, b"")  # (length of the head, its whole records)

    def described(self) -> bytes:
        """The head's whole records and the FMT records found after it."""
        if self._cut[0] != len(self.head):  # the head grew
            self._cut = (len(self.head), self.head[: dataflash.whole_records_end(self.head)])
        return self._cut[1] + self.formats

    async def define(self, data: bytes, lo: int, hi: int) -> list[int]:
        """Look for the FMT records of the types recurring in ``data`` (bytes of the log
        after ``hi``) that none found defines, between offsets ``lo`` and ``hi``; the
        types still undefined afterwards.

        Densest first: a bisection (:meth:`find`) finds one; the bytes around it, where
        an autopilot that writes formats as it first logs a message put the others it
        started at about the same time (ArduPilot's messages of dynamic ids), often hold
        the rest: every FMT record there is kept before searching again.
        """
        counts = dataflash.header_counts(data)
        # A type seldom in the bytes costs the walk little (its records are skipped); a
        # search for it would cost more than its records.
        least = max(RECURRING, len(data) / DENSE_BYTES)

        def undefined() -> list[int]:
            have = dataflash.defined_types(self.described() + data)
            recurring = np.flatnonzero(counts >= least).tolist()
            return sorted((t for t in recurring if t not in have), key=lambda t: -counts[t])

        for tid in undefined():
            if tid in self.searched or tid not in undefined():
                continue
            self.searched.add(tid)
            found, at = await self.find(tid, len(data) / counts[tid], lo, hi)
            if found is None:
                continue
            self.formats += found
            a, b = max(at - NEAR_BYTES, lo), min(at + NEAR_BYTES, hi)
            near = await self.logs.fetch_range(self.entry, a, b)
            self.fetched += b - a
            self.probes.append((a, near))
            have = dataflash.defined_types(self.described())
            self.formats += b"".join(
                rec for t, rec in dataflash.format_records(near).items() if t not in have
            )
        return [t for t in undefined() if t in self.searched]

    async def find(self, type_id: int, spacing: float, lo: int, hi: int):
        """The FMT record of ``type_id`` between offsets ``lo`` and ``hi`` and where it
        was, or (None, -1): a bisection on where the type's records begin, its FMT just
        before them. A probe of :data:`PROBE_RECORDS` records' worth of bytes
        (``spacing``: bytes from one of its records to the next) that holds the FMT ends
        the search; one that holds its records puts it before, one without them after."""
        chunk = int(np.clip(PROBE_RECORDS * spacing, PROBE_MIN, PROBE_MAX))
        fetch = self.logs.fetch_range
        while hi - lo > 2 * chunk:
            at = (lo + hi - chunk) // 2
            data = await fetch(self.entry, at, at + chunk)
            self.fetched += chunk
            self.probes.append((at, data))
            found = dataflash.format_records(data).get(type_id)
            if found is not None:
                return found, at + data.find(found)
            if dataflash.header_counts(data)[type_id]:
                hi = at + dataflash.FMT_LENGTH  # they begin before the probe ends
            else:
                lo = at + chunk - dataflash.FMT_LENGTH
        data = await fetch(self.entry, lo, hi)
        self.fetched += hi - lo
        self.probes.append((lo, data))
        found = dataflash.format_records(data).get(type_id)
        return (found, lo + data.find(found)) if found is not None else (None, -1)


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


def test_mission(
    axis: str, profile: Any, kind: str = "step", rate_deg_s: float | None = None
) -> Mission:
    """The verification's rate step (or doublet) on ``axis`` alone, as ``profile`` flies it;
    of ``rate_deg_s`` where given (a design's own verification step,
    :func:`hexagcs.tune.steps.verification_rates`)."""
    from hexagcs.tune.autotune import verification_mission

    rates = None if rate_deg_s is None else {axis: float(rate_deg_s)}
    mission = verification_mission([axis], profile, doublets=kind == "doublet", rates=rates)
    name = f"{axis}_{KINDS[kind]}"
    return dataclasses.replace(
        mission, manoeuvres=tuple(m for m in mission.manoeuvres if m.name == name)
    )


def hovering(vehicle: Any) -> bool:
    """True when the vehicle is armed in the air in one of its profile's ``hover_modes``
    (the modes that hold the altitude with the throttle stick at mid)."""
    t = vehicle.telemetry
    return t.armed and t.mode_name in vehicle.profile.hover_modes and t.altitude > 0.5


def first_pulse_metrics(dataset: Path, out: Path) -> dict[str, float]:
    """A doublet's first pulse measured as a step (up to the reversal of its set-point),
    with ``peak_ratio``, its largest rate over its amplitude
    (:func:`hexagcs.tune.autotune.doublet_from_dataset`)."""
    from hexagcs.tune.autotune import doublet_from_dataset, step_from_dataset

    z = np.load(dataset)
    t, ref = z["t"], z["ref"]
    amp = float(np.max(np.abs(ref)))
    on = np.flatnonzero(np.abs(ref) > 0.5 * amp)
    if on.size < 2:
        return {}
    sign = np.sign(ref[on[0]])
    flipped = on[np.sign(ref[on]) != sign]
    cut = int(flipped[0]) if flipped.size else len(t)
    np.savez(out, **{k: z[k][:cut] if z[k].shape[:1] == t.shape else z[k] for k in z.files})
    return {**step_from_dataset(out), **doublet_from_dataset(dataset)}


def model_step(
    design: Any, profile: Any, params: dict[str, float], t: np.ndarray, ref: np.ndarray, y0: float
) -> np.ndarray | None:
    """The identified model of a design (:class:`hexagcs.tune.design.AxisTune`) flown
    with the gains ``params`` (the vehicle's parameters with the values shown) on a rate
    step of the flown set-point ``ref`` from the rate ``y0``, at the times ``t``; None
    where the profile has no controller for those parameters.

    The controller is the one the vehicle flies for those parameters (the profile's
    ``flown_controller``, or hexa-sitl's PID (4.5) of its gains directly), stepped by
    :func:`hexagcs.tune.controllers.base.simulate_step` against the model.
    """
    from hexagcs.continuous import ContinuousModel
    from hexagcs.tune.controllers.base import simulate_step

    lm = profile.loop_model()
    if lm is None or not design.plant or len(t) < 2:
        return None
    axis = design.axis
    try:
        ctl = lm.flown_controller(params, axis)
    except UnsupportedError:
        names = profile.rate_gain_names(axis)
        try:
            gains = [params[names.p], params[names.i], params[names.d]]
            ctl = lm.loop_controller(*gains, profile.tuning_loop(params))
        except (KeyError, UnsupportedError):
            return None
        # the set-point weights shown (hexa-sitl's SPP and SPW) weigh the step as flown
        weights = {
            w: float(params[n])
            for w in profile.setpoint_weights
            if (n := getattr(names, w, None)) is not None and n in params
        }
        if weights:
            ctl = lm.weighted(ctl, weights)
    on = np.abs(ref) > 0.5 * np.max(np.abs(ref))
    amplitude = float(np.median(ref[on])) - y0 if on.any() else 0.0
    plant = ContinuousModel.from_dict(design.plant)
    tf, yf, _ = simulate_step(plant, ctl, amplitude, float(t[-1] - t[0]))
    return y0 + np.interp(t - t[0], tf, yf)


async def measure_stretch(
    vehicle: Any,
    manifest: dict[str, Any],
    mission: Any,
    axis: str,
    out_dir: Path,
    kind: str = "step",
) -> StepTest:
    """Fetch the manoeuvre's stretch of the newest log (:func:`fetch_stretch`), cut its
    dataset at the loop rate and measure it; the campaign's ``manifest`` holds the
    manoeuvre's window and the vehicle's parameters."""
    from hexagcs.campaigns.datasets import Window, write_datasets
    from hexagcs.tune.autotune import step_from_dataset

    profile = vehicle.profile
    flight = manifest["flights"][-1]
    name = f"{axis}_{KINDS[kind]}"
    win = next(w for w in flight["windows"] if w["manoeuvre"] == name)
    man = next(m for m in mission.manoeuvres if m.name == win["manoeuvre"])
    params = manifest.get("parameters", {})
    # one sample per loop run; a mission's dataset rate goes up to 400 Hz
    rate_hz = min(profile.tuning_loop(params).rate_hz, 400.0)
    mission = dataclasses.replace(mission, rate_hz=rate_hz)
    signals = profile.log_signals()
    t_wait = time.monotonic()
    entry = await newest_log(vehicle)
    t0 = time.monotonic()
    log, fetched = await fetch_stretch(
        vehicle.logs,
        entry,
        win["start_us"] * 1e-6 - BEFORE_STEP_S,
        win["end_us"] * 1e-6 + AFTER_STEP_S,
        tuple(m for m in signals.messages() if m != "MODE"),
    )
    fetch_s = time.monotonic() - t0
    path = out_dir / "stretch.bin"
    window = Window(man, int(win["start_us"]), int(win["end_us"]))
    limit = profile.output_limit(params)

    def cut_and_measure() -> tuple[Path, dict[str, float]]:
        # Off the event loop: the UI keeps streaming its sticks and heartbeat meanwhile,
        # which a vehicle hovering on an RC override timeout of its own depends on.
        path.write_bytes(log)
        write_datasets(path, [window], mission, out_dir / "datasets", limit, signals)
        dataset = out_dir / "datasets" / f"{man.name}.npz"
        if not dataset.exists():
            raise StepTestError(f"{axis}: the log's stretch held no record of the {kind}")
        if kind == "doublet":
            return dataset, first_pulse_metrics(dataset, out_dir / "first_pulse.npz")
        return dataset, step_from_dataset(dataset)

    dataset, metrics = await asyncio.to_thread(cut_and_measure)
    z = np.load(dataset)
    t = z["t"]
    return StepTest(
        axis=axis, t=t, y=z["y"], ref=z["ref"], metrics=metrics, rate_hz=rate_hz,
        fetched_bytes=fetched, log_bytes=entry.size, fetch_s=fetch_s, log_wait_s=t0 - t_wait,
        log_path=path,
        dataset=dataset, window_us=(int(win["start_us"]), int(win["end_us"])), kind=kind,
    )  # fmt: skip


class HoverFlight(Runner):
    """The campaign runner's manoeuvres flown from a hover the ground station holds.

    No take-off: the vehicle already hovers in an altitude-holding mode. As a campaign
    does, it sets the mission's parameters and the profile's flight failsafe for the
    flight, records what they replace in the manifest, holds the sticks (centred,
    throttle at mid) and watches the abort bounds, which land the vehicle. After the
    manoeuvres it lands (``land``) and restores the parameters on the ground, as a
    campaign; otherwise it puts them back in the air and leaves the vehicle hovering.
    """

    async def fly_from_hover(self, land: bool) -> dict[str, Any]:
        v = self.vehicle = self.opts.vehicle
        t = v.telemetry
        m = self.manifest
        self.flight = {"log": None, "tlog": None, "windows": [], "number": 1}
        m.data["flights"].append(self.flight)
        m.data["status"] = "running"
        self._report("reading parameters")
        self.params = await v.param.fetch_all()
        profile = v.profile
        failsafe, _why = profile.flight_failsafe(self.params, self.path)
        settings = {
            **self.mission.params,
            **profile.campaign_params(self.params, self.mission),
            **failsafe,
        }
        changed = {n: x for n, x in settings.items() if self.params.get(n) != x}
        pending = m.data.setdefault("restore", {})
        for name in changed:
            pending.setdefault(name, self.params[name])
        m.save()
        try:
            if changed:
                report = await v.param.upload(changed)
                if not report.ok:
                    raise report.error("hover: parameters not set")
                self.params.update(changed)
            m.data["parameters"] = dict(sorted(self.params.items()))
            self.vehicle.manual.sticks.spring_s = None
            self.release_sticks()
            self._holding = self.path == "pilot"  # the pilot path holds position on the sticks
            rate = PILOT_RATE_HZ if self.path == "pilot" else KEEPALIVE_HZ
            v.manual.start(rate_hz=rate, vehicle_time=True, on_send=self._on_stick_send)
            self._hover_mode = t.mode_name
            self._t_arm = t.vehicle_time_s()
            self.flight["armed_utc"] = round(time.time(), 1)
            pos = t.position
            self.start_ne = (pos.x, pos.y)
            # A hover the keys just reached may still brake its climb: a step flown on
            # that throttle transient is not the rate loop's alone.
            self._report("settle")
            end = t.vehicle_time_s() + SETTLE_MAX_S
            await self._watch(
                lambda: abs(t.climb) < SETTLED_CLIMB or t.vehicle_time_s() >= end,
                SETTLE_MAX_S,
                "settle",
            )
            if self.path == "pilot":
                await self._await_steady()
            for man in self.mission.manoeuvres:
                win = await (
                    self._fly_onboard(man) if self.path == "onboard" else self._fly_pilot(man)
                )
                self.flight["windows"].append(
                    {"manoeuvre": man.name, "start_us": win.start_us, "end_us": win.end_us}
                )
            # The log holds the stretch after the manoeuvre once the vehicle has flown it.
            self._report("after the manoeuvre")
            await self._sleep_vehicle(AFTER_STEP_S + SPARE_S, "after the manoeuvre")
            if land:
                await self._land()
        except CampaignAborted as exc:
            await self._abort(str(exc))
            raise
        finally:
            if t.armed:
                await self._restore_params(in_air=True)
            m.data["status"] = "complete"
            m.save()
        return m.data


async def fly_step(
    app: HexaApp,
    axis: str,
    out_dir: Path,
    progress: Callable[[Progress], None] | None = None,
    kind: str = "step",
    rate_deg_s: float | None = None,
) -> StepTest:
    """Fly ``hexagcs verify``'s rate step (or doublet) on ``axis`` of the UI's vehicle in
    the autopilot's rate mode as its profile flies it (of ``rate_deg_s`` where given), and
    measure it from the end of the log (:func:`measure_stretch`). A vehicle that hovers
    flies it from there (:class:`HoverFlight`); one on the ground takes off and lands."""
    from hexagcs.campaigns.runner import Options
    from hexagcs.tui.campaignrun import fly_on_connected_vehicle

    vehicle = app.vehicle
    if vehicle is None:
        raise NoVehicleError("no vehicle connected")
    wall0 = time.monotonic()
    profile = vehicle.profile
    if not profile.log_stretch_readable:
        # Refused before anything flies.
        raise UnsupportedError(
            f"the step test reads a stretch of a DataFlash log, and {profile.label} writes "
            f"{profile.log_format or 'another kind of log'}: fly the step with `hexagcs "
            "autotune` (its verification) and read it from the downloaded log"
        )
    mission = test_mission(axis, profile, kind, rate_deg_s)
    out_dir.mkdir(parents=True, exist_ok=True)
    from_hover = hovering(vehicle)
    if from_hover:
        opts = Options(vehicle=vehicle, progress=progress, download_log=False, fit_to_vehicle=False)
        await app.pause_rc()
        try:
            manifest = await HoverFlight(mission, out_dir, opts).fly_from_hover(
                land=not profile.log_served_armed
            )
        finally:
            # The keys have the sticks again: mid stick holds the altitude in the hover
            # modes; zero once landed.
            await vehicle.manual.stop(release=False)
            app.transmitter.centre(throttle=0.5 if vehicle.telemetry.armed else 0.0)
            app.resume_rc()
    else:
        result = await fly_on_connected_vehicle(app, mission, out_dir, progress, download_log=False)
        manifest = result.manifest
    flown = time.monotonic()
    step = await measure_stretch(vehicle, manifest, mission, axis, out_dir, kind)
    step.wall_s = time.monotonic() - wall0
    step.flight_wall_s = flown - wall0
    step.from_hover = from_hover
    return step
