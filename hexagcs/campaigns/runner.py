"""Fly a mission: pre-flight checks, take-off, manoeuvres, landing, log, datasets.

One campaign directory holds everything a later identification needs and a person wants
to check: ``manifest.json`` (mission, parameters, software version, seed, timings,
drift, and for a local SITL the true hover dynamics), the onboard ``flightN.bin`` logs,
the ``sessionN.tlog`` of each connection, and ``datasets/``. The manifest is rewritten
atomically after every step, so an interrupted campaign leaves a valid directory that
``--resume`` continues in a new flight; data already there is never overwritten. An
estimation or validation manoeuvre whose log dropped its records is flown again the same
way, and its best-recorded flight is the one in ``datasets/``
(:mod:`~hexagcs.campaigns.reflights`).

The parts: :mod:`~hexagcs.campaigns.manifest` (the directory's record),
:mod:`~hexagcs.campaigns.pilot` (manoeuvres flown with the sticks, the manual-throttle
hold), :mod:`~hexagcs.campaigns.onboard` (manoeuvres the vehicle's System ID mode flies), :mod:`~hexagcs.campaigns.logsync` (which log each flight wrote, its download) and
this module's :class:`Runner`, which orchestrates them: pre-flight, take-off, the onboard
manoeuvres, landing, restoring the parameters, the datasets.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hexagcs.autopilots import manifest_profile
from hexagcs.campaigns import reflights
from hexagcs.campaigns.datasets import campaign_datasets, saturation_warnings
from hexagcs.campaigns.fitting import FittedFlight
from hexagcs.campaigns.hold import ForeignWatch, busy
from hexagcs.campaigns.limits import vehicle_problems
from hexagcs.campaigns.logsync import LogSync
from hexagcs.campaigns.manifest import Manifest
from hexagcs.campaigns.mission import Manoeuvre, Mission, check_params
from hexagcs.campaigns.onboard import OnboardPath
from hexagcs.campaigns.pilot import PILOT_RATE_HZ, SETTLED_CLIMB, PilotPath
from hexagcs.campaigns.points import OperatingPoints
from hexagcs.campaigns.reflights import RECORDED_MIN, REFLIGHTS
from hexagcs.campaigns.settings import VehicleSettings
from hexagcs.errors import (
    EXIT_INCOMPLETE,
    HexaError,
    NoVehicleError,
    RefusedError,
    VehicleBusyError,
)
from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import Vehicle, connect

LINK_LOST_S = 3.0  # s without a heartbeat, wall and vehicle time (Telemetry.heartbeat_missing)
TAKEOFF_ATTEMPTS = 3
FAST_VEHICLE = 2.0  # vehicle seconds per wall second above which the vehicle is a fast SITL
DISARM_DELAY_FAST = 127.0  # s, DISARM_DELAY (its maximum) while a fast SITL flies a campaign
SETTLE_MAX_S = 10.0  # vehicle seconds to wait for it beyond the mission's settle_s
KEEPALIVE_HZ = 10.0  # RC override rate otherwise, in vehicle time
SATURATED_WARN = 0.05  # share of a window at the virtual-control limit worth a warning
POSITION_WAIT_S = 20.0  # vehicle s of hover to wait for a position good enough for LOITER


class CampaignAborted(HexaError):
    """The campaign stopped for safety (angle bound, lost link); the directory is valid."""

    exit_code = EXIT_INCOMPLETE


@dataclass
class Progress:
    """What the runner reports while it flies."""

    phase: str
    manoeuvre: str = ""
    done_s: float = 0.0
    total_s: float = 0.0
    mode: str = ""
    armed: bool = False
    altitude: float = 0.0
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    drift_m: float = 0.0
    #: The manoeuvre's place in the mission (1-based) and the mission's manoeuvres; 0
    #: outside a manoeuvre.
    number: int = 0
    count: int = 0

    @property
    def left_s(self) -> float:
        return max(self.total_s - self.done_s, 0.0)


@dataclass
class Options:
    """How to run a campaign."""

    address: str | None = None
    speedup: float | str = "max"
    resume: bool = False
    path: str | None = None  # override the mission's path
    stop_after: int | None = None  # stop (as if interrupted) after this many manoeuvres
    progress: Callable[[Progress], None] | None = None
    seed: int | None = None
    timeout_scale: float = 1.0
    # The vehicle at ``address`` is a hexa-sitl whose parameters describe its model: record
    # the exact hover dynamics as for a SITL the runner starts itself.
    sim_truth: bool = False
    # Flown once the vehicle hovers, instead of the mission's manoeuvres (another tuner,
    # such as ArduPilot's AutoTune): called with the runner, it may land and disarm the
    # vehicle itself; the runner lands it otherwise and restores its settings as always.
    hover_task: Callable[[Runner], Awaitable[None]] | None = None
    # Download the flight's log after landing (the datasets come from it).
    download_log: bool = True
    # Fly over this connection, already open (a ground station's own: the terminal UI's,
    # whose ``udpin`` port a second connection could not bind), instead of opening one to
    # ``address``; it is left open afterwards.
    vehicle: Vehicle | None = None
    # Fit the amplitudes and the excitation's position hold to the vehicle as it hovers
    # (:meth:`Runner._fit_to_vehicle`): an identification campaign's. A test flight whose
    # steps are judged against their commanded size (a verification) flies them as written.
    fit_to_vehicle: bool = True
    # Flights after the first of an identification manoeuvre whose log dropped its records
    # (:mod:`~hexagcs.campaigns.reflights`; 0: none). A test flight (``fit_to_vehicle``
    # False) flies none: a verification flies its steps again by its own rule.
    reflights: int = REFLIGHTS
    # Share of a manoeuvre's samples on log records under which it is flown again.
    recorded_min: float = RECORDED_MIN


@dataclass
class CampaignResult:
    out_dir: Path
    manifest: dict[str, Any]
    wall_s: float
    sim_s: float
    datasets: list[dict] = field(default_factory=list)

    @property
    def status(self) -> str:
        return self.manifest["status"]


class Runner(FittedFlight, OnboardPath, PilotPath, LogSync, OperatingPoints, VehicleSettings):
    """Flies one mission against one vehicle connection."""

    def __init__(self, mission: Mission, out_dir: Path, opts: Options) -> None:
        self.mission = mission
        self.out = Path(out_dir)
        self.opts = opts
        self.path = opts.path or mission.path
        self.manifest = Manifest(self.out, mission, opts.resume)
        self.vehicle: Vehicle | None = None
        self.foreign: ForeignWatch | None = None  # signs of another ground station
        self._hover_mode = ""  # the mode the vehicle hovers in between manoeuvres
        self.sitl: LocalSitl | None = None
        self.flight: dict[str, Any] = {}
        self.start_ne = (0.0, 0.0)
        self.max_drift = 0.0
        self.params: dict[str, float] = {}
        self._hb_sent = -math.inf  # vehicle time of our last heartbeat from the stick stream
        self._landing = False  # the runner itself commanded LAND
        # Pilot path: the runner holds position with the sticks between manoeuvres too.
        self._holding = False
        self._last_send = None  # vehicle time of the last stick send of a manoeuvre
        self._stick_gap = 0.0  # longest interval between two such sends (vehicle s)
        self._hover_samples = []
        self._init_fitting()

    # -- reporting ------------------------------------------------------------------------
    def _report(self, phase: str, man: str = "", done: float = 0.0, total: float = 0.0) -> None:
        if self.opts.progress is None or self.vehicle is None:
            return
        t = self.vehicle.telemetry
        names = [x.name for x in self.mission.manoeuvres]
        self.opts.progress(
            Progress(
                phase=phase,
                manoeuvre=man,
                number=names.index(man) + 1 if man in names else 0,
                count=len(names) if man in names else 0,
                done_s=done,
                total_s=total,
                mode=t.mode_name,
                armed=t.armed,
                altitude=t.altitude,
                roll_deg=math.degrees(t.attitude.roll),
                pitch_deg=math.degrees(t.attitude.pitch),
                drift_m=self._drift(),
            )
        )

    def _drift(self) -> float:
        if self.vehicle is None:
            return 0.0
        pos = self.vehicle.telemetry.position
        d = math.hypot(pos.x - self.start_ne[0], pos.y - self.start_ne[1])
        self.max_drift = max(self.max_drift, d)
        return d

    # -- for a hover task (Options.hover_task) ------------------------------------------
    async def watch(self, done: Callable[[], bool], vehicle_s: float, what: str) -> None:
        """Wait until ``done()``, within the mission's safety bounds (an abort raises
        :class:`CampaignAborted`; the runner then lands the vehicle)."""
        await self._watch(done, vehicle_s, what)

    def report(self, phase: str) -> None:
        """Tell the progress callback what the flight does now."""
        self._report(phase)

    def release_sticks(self) -> None:
        """Centre the sticks and stop holding position with them."""
        self._holding = False
        if self.vehicle is not None:
            self.vehicle.manual.sticks.set(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.5)

    def wall_timeout(self, vehicle_s: float) -> float:
        """Wall seconds allowed for ``vehicle_s`` of vehicle time."""
        return self._timeout(vehicle_s)

    # -- connection ---------------------------------------------------------------------
    async def _connect(self) -> None:
        n = len(self.manifest.data["flights"]) + 1
        tlog = self.out / f"session{n}.tlog"
        if self.opts.vehicle is not None:
            self.vehicle = self.opts.vehicle
            self.foreign = ForeignWatch(self.vehicle)
            self.manifest.data["vehicle"] = {
                "address": "the ground station's connection",
                "speedup": None,
                "system": self.vehicle.target_system,
            }
            self.flight = {"log": None, "tlog": None, "windows": [], "number": n}
            return
        address = self.opts.address
        if address is None:
            seed = self.opts.seed if self.opts.seed is not None else self.mission.seed
            self.sitl = LocalSitl(
                speedup=self.opts.speedup, state_dir=self.out / "vehicle", seed=seed + n - 1
            )
            self.sitl.start()
            address = await self.sitl.wait_ready()
        self.vehicle = await connect(address, timeout=15.0, tlog_path=tlog)
        self.foreign = ForeignWatch(self.vehicle)
        self.manifest.data["vehicle"] = {
            "address": address if self.opts.address else "local hexa-sitl",
            "speedup": self.opts.speedup if self.opts.address is None else None,
            "system": self.vehicle.target_system,
        }
        self.flight = {"log": None, "tlog": tlog.name, "windows": [], "number": n}

    async def _close(self) -> None:
        if self.foreign is not None:
            self.foreign.close()
        if self.vehicle is not None and self.vehicle is not self.opts.vehicle:
            with contextlib.suppress(Exception):
                await self.vehicle.close()
        if self.sitl is not None:
            await asyncio.to_thread(self.sitl.stop)

    # -- flight phases -------------------------------------------------------------------
    def _timeout(self, vehicle_s: float) -> float:
        """Wall-clock limit for something that takes ``vehicle_s`` of vehicle time."""
        return (10.0 * vehicle_s + 15.0) * self.opts.timeout_scale

    def _check_safe(self) -> str | None:
        t = self.vehicle.telemetry
        bound = self.mission.abort_angle_deg
        if abs(math.degrees(t.attitude.roll)) > bound:
            return f"roll {math.degrees(t.attitude.roll):.1f}° beyond the {bound:g}° bound"
        if abs(math.degrees(t.attitude.pitch)) > bound:
            return f"pitch {math.degrees(t.attitude.pitch):.1f}° beyond the {bound:g}° bound"
        if t.heartbeat_missing(LINK_LOST_S):
            return f"link lost (no heartbeat for {t.heartbeat_age:.1f} s)"
        if self._flying and not t.armed and not self._landing:
            return self._own_disarm()
        if t.mode_name == self.vehicle.profile.land_mode and not self._landing:
            said = [x.text for x in list(t.messages)[-5:] if "ailsafe" in x.text]
            return "the vehicle is landing by itself" + (f" ({said[-1]})" if said else "")
        if self.mission.max_drift_m and self._drift() > self.mission.max_drift_m:
            return f"drifted {self._drift():.1f} m from the start (limit {self.mission.max_drift_m:g} m)"
        return None

    async def _watch(self, done: Callable[[], bool], vehicle_s: float, what: str) -> None:
        """Wait until ``done()`` while checking the safety bounds on every message."""
        reason: list[str] = []

        def pred(_t) -> bool:
            why = self._check_safe()
            if why:
                reason.append(why)
                return True
            return done()

        loop = asyncio.get_running_loop()
        deadline = loop.time() + self._timeout(vehicle_s)
        while True:
            try:
                await self.vehicle.telemetry.wait_for(pred, min(1.0, deadline - loop.time()))
            except TimeoutError:
                if reason:
                    break
                if self._check_safe():
                    reason.append(self._check_safe())
                    break
                if loop.time() >= deadline:
                    raise NoVehicleError(
                        f"{what}: not done within {self._timeout(vehicle_s):.0f} s of wall time"
                    ) from None
                continue
            break
        if reason:
            raise CampaignAborted(f"{what}: {reason[0]}")

    async def _sleep_vehicle(self, seconds: float, what: str) -> None:
        t = self.vehicle.telemetry
        end = t.vehicle_time_s() + seconds
        await self._watch(lambda: t.vehicle_time_s() >= end, seconds, what)

    async def _preflight(self) -> None:
        v = self.vehicle
        t = v.telemetry
        self._report("pre-flight checks")
        if t.armed:
            raise VehicleBusyError(busy_message(t))
        self.params = await v.param.fetch_all()
        profile = v.profile
        problems = vehicle_problems(self.mission, profile, self.params, self.path)
        if problems:
            raise RefusedError(
                f"pre-flight: {profile.name} cannot fly this mission: " + "; ".join(problems)
            )
        self.manifest.data["autopilot"] = {"profile": profile.key, "label": profile.label}
        wanted = dict(self.mission.params)
        flown = {**self.params, **wanted}
        # Logging and the like, and the failsafe settings: for this flight only.
        failsafe, why = profile.flight_failsafe(self.params, self.path)
        # What the autopilot needs besides (PX4: its stick and link losses land it, its
        # pre-flight disarm waits for a fast SITL's climb).
        failsafe = {**failsafe, **profile.flight_params(self.params, v.telemetry.clock.speed)}
        settings = {
            **profile.campaign_params(flown, self.mission),
            **failsafe,
            **self._take_off_settings(),
        }
        # The System ID parameters the manoeuvres set are put back too; those the vehicle
        # hides until SID_AXIS is set are recorded when they appear (_record_originals).
        onboard = self.path == "onboard"
        sid = {
            n for m, _ in self._todo() if onboard for g in self._sid_groups(profile, m) for n in g
        }
        settings.update(
            {n: self.params[n] for n in sorted(sid) if n in self.params and n not in settings}
        )
        wanted.update({n: x for n, x in settings.items() if n not in sid})
        check_params(self.mission, dict.fromkeys(self.params), "the vehicle")
        unknown = [n for n in wanted if n not in self.params]
        if unknown:
            raise RefusedError(f"pre-flight: the vehicle has no parameter {', '.join(unknown)}")
        # What to put back is on disk before anything changes, so that a ground station
        # killed from here on leaves the record --resume restores. A value still waiting
        # there is the original: the one on the vehicle now may be ours from a dead run.
        pending = self.manifest.data.setdefault("restore", {})
        for name in settings:
            pending.setdefault(name, self.params[name])
        note = "; ".join(f"{n} {_num(x)}" for n, x in failsafe.items())
        self.manifest.data["failsafe"] = {"set": failsafe, "why": why}
        self.manifest.save()
        self._report(f"failsafe: {note} for this flight, restored after it ({why})")
        await self._note_logs_before()
        report = await v.param.upload(wanted)
        if not report.ok:
            raise report.error("pre-flight: parameters not set")
        at_boot = profile.campaign_reboot_params(self.params, settings)
        self.params.update(wanted)
        if at_boot:
            await self._reboot(at_boot)
        self.manifest.data["parameters"] = dict(sorted(self.params.items()))
        if self.sitl is not None or self.opts.sim_truth:
            from sitl.model.linearize import truth_summary

            with contextlib.suppress(Exception):
                self.manifest.data["truth"] = truth_summary(self.params)
        self.manifest.save()

    def _take_off_settings(self) -> dict[str, float]:
        """``DISARM_DELAY`` for the take-off of a vehicle far faster than real time.

        Armed at idle on the ground, the vehicle disarms after DISARM_DELAY of its own
        time: at --speedup max 10 s pass in a few wall milliseconds, less than a loaded
        ground station may take to send the climb. It is longer for the take-off only
        (:meth:`_after_take_off` puts the vehicle's value back once it flies), so that a
        vehicle its ground station left on the ground disarms as it normally does.
        """
        if "DISARM_DELAY" in self.mission.params:
            return {"DISARM_DELAY": self.mission.params["DISARM_DELAY"]}
        speed = self.vehicle.telemetry.clock.speed
        delay = self.params.get("DISARM_DELAY", 0.0)
        if speed > FAST_VEHICLE and 0.0 < delay < DISARM_DELAY_FAST:
            return {"DISARM_DELAY": DISARM_DELAY_FAST}
        return {}

    async def _after_take_off(self) -> None:
        """The vehicle's own DISARM_DELAY back once it flies (see :meth:`_take_off_settings`)."""
        own = (self.manifest.data.get("restore") or {}).get("DISARM_DELAY")
        if own is None or "DISARM_DELAY" in self.mission.params:
            return
        if self.params.get("DISARM_DELAY") == own:
            return
        report = await self.vehicle.param.upload({"DISARM_DELAY": own})
        if report.ok:
            self.params["DISARM_DELAY"] = own
        else:
            self.manifest.data.setdefault("events", []).append(
                f"DISARM_DELAY stayed at {_num(self.params['DISARM_DELAY'])} s in flight "
                "(setting it back was not confirmed); it is restored after landing"
            )

    async def _take_off(self) -> None:
        v = self.vehicle
        t = v.telemetry
        self._report("take-off")
        sticks = v.manual.sticks
        sticks.spring_s = None
        sticks.set(roll=0, pitch=0, yaw=0, throttle=0.5)
        rate = PILOT_RATE_HZ if self.path == "pilot" else KEEPALIVE_HZ
        v.manual.start(rate_hz=rate, vehicle_time=True, on_send=self._on_stick_send)
        takeoff_mode = v.profile.takeoff_mode
        await v.action.set_mode(takeoff_mode)
        target = self.mission.altitude_m
        climb_s = target / 1.0 + 5.0
        for attempt in range(1, TAKEOFF_ATTEMPTS + 1):
            self.foreign.check(takeoff_mode)
            await v.arm(progress=self._on_ready_progress)
            # Climb at once: the stick may not be above mid while arming (as ArduPilot),
            # and an armed vehicle left at idle on the ground disarms after DISARM_DELAY
            # of vehicle time, a few milliseconds of wall time at --speedup max.
            sticks.set(throttle=0.85)
            v.manual.send_once()
            self._t_arm = t.vehicle_time_s()
            self._armed_text_seq = t.text_seq
            self.flight.setdefault("armed_utc", round(time.time(), 1))
            pos = t.position
            self.start_ne = (pos.x, pos.y)
            await self._watch(
                lambda: t.altitude >= target - 0.3 or not t.armed, climb_s, "take-off"
            )
            if t.armed:
                break
            # Disarmed on the ground before the climb command arrived: arm again.
            sticks.set(throttle=0.5)
            v.manual.send_once()
            self.manifest.data.setdefault("events", []).append(
                f"take-off: disarmed at idle before the climb command (attempt {attempt})"
            )
        else:
            raise HexaError(
                f"take-off: the vehicle disarmed on the ground {TAKEOFF_ATTEMPTS} times"
            )
        sticks.set(throttle=0.5)
        self._holding = self.path == "pilot"
        if self.mission.position_hold and self.path == "onboard":
            await self._hold_position()
        self._hover_mode = t.mode_name
        self.hold_ne = (t.position.x, t.position.y)
        self._flying = True
        self._report("settle")
        await self._settle()

    async def _settle(self) -> None:
        """Hover ``settle_s``, then until the climb has died out (at most SETTLE_MAX_S more).

        The climb overshoots the target height (after the take-off, or a new operating
        point's payload); an excitation that starts while the altitude loop still brakes it
        is flown on a throttle transient.
        """
        t = self.vehicle.telemetry
        await self._sleep_vehicle(self.mission.settle_s, "settle")
        end = t.vehicle_time_s() + SETTLE_MAX_S
        await self._watch(
            lambda: abs(t.climb) < SETTLED_CLIMB or t.vehicle_time_s() >= end,
            SETTLE_MAX_S,
            "settle",
        )
        if self.opts.fit_to_vehicle:
            await self._fit_to_vehicle(await self._measure_hover())

    async def _hold_position(self) -> None:
        """LOITER, once the vehicle has a position for it; else ALT_HOLD and the sticks.

        An autopilot may arm in ALT_HOLD before its position estimate is good (ArduCopter
        does, refusing LOITER with "requires position" for a while after).
        """
        v = self.vehicle
        t = v.telemetry
        end = t.vehicle_time_s() + POSITION_WAIT_S
        while True:
            try:
                await v.action.set_mode(v.profile.position_mode)
                return
            except RefusedError as exc:
                if t.vehicle_time_s() >= end:
                    self.manifest.data.setdefault("events", []).append(
                        f"LOITER refused ({exc}): position held with the sticks in ALT_HOLD"
                    )
                    self._holding = True
                    return
            await self._sleep_vehicle(1.0, "waiting for a position")

    def _own_failsafe(self) -> str | None:
        """Why the vehicle left the hover mode by itself, when its failsafe said so since the
        take-off (PX4 enters Hold first): not another ground station's doing."""
        t = self.vehicle.telemetry
        if not self._hover_mode or t.mode_name == self._hover_mode:
            return None
        said = [x.text for x in t.texts_since(self._armed_text_seq) if "ailsafe" in x.text]
        if not said:
            return None
        return (
            f"the vehicle's failsafe took over ({said[-1].strip()}; mode {t.mode_name}); "
            "a ground station too slow for its vehicle pauses its sticks (a lower --speedup "
            "or a less loaded machine keeps them steady)"
        )

    _armed_text_seq = 0

    def _on_ready_progress(self, state) -> None:
        self._report("pre-arm: " + ("ready" if state.ready else "; ".join(state.problems)))

    # Manual throttle (ArduCopter's SYSTEMID is entered from STABILIZE): the runner flies
    # the throttle stick at the hover throttle and holds height and position with slow
    # stick loops, as a pilot would; the vehicle holds neither in these modes.
    _manual_thr: tuple[float, float, Manoeuvre] | None = None  # (hover 0…1, height, manoeuvre)
    # (vehicle s, throttle 0…1, climb m/s) of the hover, one per stick send
    _hover_samples: list[tuple[float, float, float]] = []

    async def _land(self) -> None:
        v = self.vehicle
        t = v.telemetry
        self._report("landing")
        self._holding = False
        self._landing = True
        with contextlib.suppress(HexaError):
            await v.action.set_mode(v.profile.land_mode)
        await t.wait_for(lambda tt: not tt.armed, self._timeout(60.0))
        await v.manual.stop()
        await self._restore_params()

    async def _abort(self, why: str) -> None:
        """Level the vehicle and land it after a safety stop."""
        v = self.vehicle
        if v is None or "armed_utc" not in self.flight:
            return  # never armed: nothing to land (the settings come back in run's finally)
        self._pilot = None
        self._holding = False
        self._landing = True
        with contextlib.suppress(Exception):
            v.manual.sticks.set(roll=0, pitch=0, yaw=0, throttle=0.5)
            await v.action.set_mode(v.profile.land_mode)
            await v.telemetry.wait_for(lambda tt: not tt.armed, self._timeout(60.0))
            await self._restore_params()

    def _todo(self) -> list[tuple[Manoeuvre, float]]:
        done = self.manifest.done
        return [(man, s) for man, s in self.mission.schedule() if man.name not in done]

    def _without_dataset(self) -> list[str]:
        have = {d["manoeuvre"] for d in self.manifest.data.get("datasets", [])}
        return [x.name for x in self.mission.manoeuvres if x.name not in have]

    # -- the whole campaign --------------------------------------------------------------
    async def run(self) -> CampaignResult:
        m = self.manifest
        wall0 = time.monotonic()
        task = self.opts.hover_task
        if (
            task is None
            and not self._todo()
            and not self._flights_without_log()
            and not m.data.get("restore")
        ):
            return self._finish("complete", "", wall0)
        await self._connect()
        try:
            if self.vehicle.telemetry.armed:
                # Not ours to take over: after a ground station died the vehicle is landing
                # on its failsafe (or a pilot flies it). Nothing is sent to it.
                raise VehicleBusyError(busy_message(self.vehicle.telemetry))
            # Nothing is sent to a vehicle another ground station drives or holds.
            await self.foreign.listened()
            self.foreign.check()
            await self._restore_params()
            await self._fetch_missing_logs()
        except HexaError as exc:
            await self._close()
            if isinstance(exc, VehicleBusyError):
                raise
            raise type(exc)(
                f"log download failed again: {exc} (data so far in {self.out})"
            ) from exc
        todo = self._todo()
        if not todo and task is None:
            await self._close()
            return self._finish("complete", "", wall0)
        status, reason = "running", ""
        failure: HexaError | None = None
        t = self.vehicle.telemetry
        try:
            m.data["status"] = "running"
            m.data["flights"].append(self.flight)
            m.save()
            await self._preflight()
            self._t_arm = t.vehicle_time_s()
            await self._take_off()
            await self._after_take_off()
            if task is not None:
                self._flying = False  # a hover task may land and disarm the vehicle itself
                await task(self)
            for i, (man, _start) in enumerate(todo if task is None else []):
                if man.name in m.done:
                    continue  # flown with its group
                if self.opts.stop_after is not None and i >= self.opts.stop_after:
                    status, reason = "interrupted", f"stopped after {i} manoeuvre(s) as asked"
                    break
                own = self._own_failsafe()
                if own:
                    raise CampaignAborted(f"before {man.name}: {own}")
                why = self.foreign.problem(self._hover_mode)
                if why:
                    raise CampaignAborted(f"before {man.name}: {busy(why)}")
                await self._enter_point(man)
                w0 = time.monotonic()
                group = [x for x in self.mission.group_of(man) if x.name not in m.done]
                win = await self._fly_fitted(man, group)
                for member in group:  # one window, a dataset each
                    self.flight["windows"].append(
                        {
                            "manoeuvre": member.name,
                            "start_us": win.start_us,
                            "end_us": win.end_us,
                            "wall_s": round(time.monotonic() - w0, 3),
                            **({"point": member.point} if member.point else {}),
                            **(
                                {"stick_gap_ms": round(self._stick_gap * 1000.0, 1)}
                                if self.path == "pilot"
                                else {}
                            ),
                        }
                    )
                    m.done.append(member.name)
                self.flight["drift_m"] = round(self.max_drift, 2)
                m.save()
                self._report("gap")
                await self._sleep_vehicle(self.mission.gap_s, "gap")
                if self.path == "pilot" and self.mission.position_hold:
                    await self._await_steady()
                elif self._hover_mode == self.vehicle.profile.position_mode:
                    await self._recentre()
            await self._land()
            self.flight["sim_s"] = round(t.vehicle_time_s() - self._t_arm, 2)  # armed time
            if status == "running":
                status = "complete" if not self._todo() else "interrupted"
        except CampaignAborted as exc:
            status, reason = "aborted", str(exc)
            await self._abort(reason)
        except (asyncio.CancelledError, KeyboardInterrupt):
            status, reason = "interrupted", "interrupted by the user"
            await self._abort(reason)
        except HexaError as exc:
            status, reason, failure = "failed", str(exc), exc
            await self._abort(reason)
        finally:
            self.flight["drift_m"] = round(self.max_drift, 2)
            try:
                if self.vehicle is not None and not self.vehicle.telemetry.armed:
                    await self._restore_params()  # again, should landing have missed it
                    if self.opts.download_log:
                        await self._download()
            except HexaError as exc:
                reason = (reason + "; " if reason else "") + f"log download failed: {exc}"
                if status == "complete":
                    # every manoeuvre flown but not its record: --resume only downloads it
                    status = "interrupted"
                    reason += "; --resume downloads it"
            if m.data.get("restore"):
                names = ", ".join(m.data["restore"])
                reason = (reason + "; " if reason else "") + (
                    f"{names} not restored yet (the vehicle did not land while connected); "
                    "--resume restores them"
                )
            await self._close()
        result = self._finish(status, reason, wall0)
        if result.status == "aborted":
            raise CampaignAborted(f"campaign aborted: {reason} (data so far in {self.out})")
        if result.status == "failed":
            kind = type(failure) if failure is not None else HexaError
            raise kind(f"campaign failed: {reason} (data so far in {self.out})")
        return result

    def _finish(self, status: str, reason: str, wall0: float) -> CampaignResult:
        """Record the end of this run; "complete" only when every manoeuvre has a dataset."""
        m = self.manifest
        wall = time.monotonic() - wall0
        m.data["timings"] = {
            "wall_s": round(m.data.get("timings", {}).get("wall_s", 0.0) + wall, 3),
            "sim_s": round(sum(f.get("sim_s", 0.0) for f in m.data["flights"]), 2),
        }
        m.data["status"], m.data["reason"] = status, reason
        m.save()
        result = self._result()
        lacking = self._without_dataset()
        if status == "complete" and lacking:
            m.data["status"] = "incomplete"
            m.data["reason"] = f"no dataset for {', '.join(lacking)}; --resume flies them again"
            m.save()
        return result

    def _result(self) -> CampaignResult:
        m = self.manifest
        profile = manifest_profile(m.data)
        out_max = profile.output_limit(m.data.get("parameters", {}))
        flights = [f for f in m.data["flights"] if f.get("log")]
        flown = [(f["number"], self.out / f["log"], f["windows"]) for f in flights]
        datasets, records = campaign_datasets(
            flown, self.mission, self.out / "datasets", out_max, profile.log_signals()
        )
        m.data["datasets"], m.data["records"] = datasets, records
        m.data["warnings"] = saturation_warnings(datasets, out_max, SATURATED_WARN)
        if self.opts.fit_to_vehicle:  # a test flight's steps are judged by their own rule
            m.data["warnings"] += reflights.holed_warnings(
                records, self.opts.reflights, self.opts.recorded_min
            )
        m.save()
        t = m.data.get("timings", {})
        return CampaignResult(self.out, m.data, t.get("wall_s", 0.0), t.get("sim_s", 0.0), datasets)

    def fly_again(self, names: list[str]) -> None:
        """Give ``names`` back to the schedule: flown again in the next flight."""
        done = self.manifest.done
        done[:] = [n for n in done if n not in names]
        records = self.manifest.data.get("records", {})
        said = ", ".join(f"{n} {100 * reflights.kept_share(records[n]):.0f} %" for n in names)
        self.manifest.data.setdefault("events", []).append(
            f"the log kept under {100 * self.opts.recorded_min:.0f} % of the records of "
            f"{said} (the best flight's share): flown again in flight "
            f"{len(self.manifest.data['flights']) + 1}"
        )
        self.manifest.save()


def _num(x: float) -> str:
    """A parameter value as people write it (5, -1, 0.25)."""
    return f"{x:g}"


def busy_message(t: Any) -> str:
    """Why a campaign leaves an armed vehicle alone, and what to do."""
    return (
        f"the vehicle is armed ({t.mode_name}, {t.altitude:.1f} m): a campaign takes off "
        "from the ground only and sends nothing to a vehicle in the air; land it (a "
        "ground station that died leaves it to its failsafe, which lands it "
        "FS_GCS_TIMEOUT after the last heartbeat) and run again"
    )


async def run_campaign(
    mission: Mission, out_dir: Path, opts: Options | None = None
) -> CampaignResult:
    """Fly ``mission`` and fill ``out_dir``; see the module docstring.

    An identification campaign (``opts.fit_to_vehicle``, no hover task, its log
    downloaded) flies again, in a flight of their own, the estimation and validation
    manoeuvres whose log kept under :data:`~hexagcs.campaigns.reflights.RECORDED_MIN` of
    their records, up to ``opts.reflights`` times, and keeps the best-recorded flight of
    each (the manifest's ``records``).
    """
    opts = opts or Options()
    result = await Runner(mission, out_dir, opts).run()
    own = opts.fit_to_vehicle and opts.hover_task is None and opts.download_log
    while own and result.status == "complete":
        shares = reflights.shares_of(result.manifest.get("records", {}))
        again = reflights.to_fly_again(shares, opts.recorded_min, opts.reflights)
        if not again:
            break
        runner = Runner(mission, out_dir, dataclasses.replace(opts, resume=True))
        runner.fly_again(again)
        result = await runner.run()
    return result
