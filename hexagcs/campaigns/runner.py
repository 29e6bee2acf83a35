"""Fly a mission: pre-flight checks, take-off, manoeuvres, landing, log, datasets.

One campaign directory holds everything a later identification needs and a person wants
to check: ``manifest.json`` (mission, parameters, software version, seed, timings,
drift, and for a local SITL the true hover dynamics), the onboard ``flightN.bin`` logs,
the ``sessionN.tlog`` of each connection, and ``datasets/``. The manifest is rewritten
atomically after every step, so an interrupted campaign leaves a valid directory that
``--resume`` continues in a new flight; data already there is never overwritten.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import platform
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexagcs import __version__, jsontext
from hexagcs.autopilots import manifest_profile
from hexagcs.campaigns import manoeuvres as mv
from hexagcs.campaigns.datasets import Window, saturation_warnings, write_datasets
from hexagcs.campaigns.limits import vehicle_problems
from hexagcs.campaigns.mission import Manoeuvre, Mission, check_params
from hexagcs.errors import (
    EXIT_INCOMPLETE,
    FileFormatError,
    HexaError,
    NoVehicleError,
    RefusedError,
    VehicleBusyError,
)
from hexagcs.localsitl import LocalSitl
from hexagcs.vehicle import Vehicle, connect
from sitl.fileio import atomic_write_text

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
LINK_LOST_S = 3.0  # wall seconds without a heartbeat before the campaign gives up
TAKEOFF_ATTEMPTS = 3
FAST_VEHICLE = 2.0  # vehicle seconds per wall second above which the vehicle is a fast SITL
DISARM_DELAY_FAST = 127.0  # s, DISARM_DELAY (its maximum) while a fast SITL flies a campaign
SETTLED_CLIMB = 0.1  # m/s: the height is steady enough to start a manoeuvre
SETTLE_MAX_S = 10.0  # vehicle seconds to wait for it beyond the mission's settle_s
PILOT_RATE_HZ = 50.0  # RC override rate of the pilot path, in vehicle time
KEEPALIVE_HZ = 10.0  # RC override rate otherwise, in vehicle time
STEADY_SPEED = 0.3  # m/s horizontal: the pilot path starts a manoeuvre from a steady hover
STEADY_TILT = math.radians(3.0)  # ... level within this
STEADY_MAX_S = 8.0  # vehicle seconds a gap may be stretched to reach that
LATE_STICKS = 5  # stick periods between two sends beyond which the stream fell behind
SATURATED_WARN = 0.05  # share of a window at the virtual-control limit worth a warning
POSITION_WAIT_S = 20.0  # vehicle s of hover to wait for a position good enough for LOITER
DOWNLOAD_ATTEMPTS = 4  # tries of a stalled log download, each resuming the last
HOVER_SAMPLES = 50  # last throttle reports of the hover whose median is the hover throttle
HOLD_KP = 0.03  # throttle (0…1) per m of height lost, in manual-throttle modes
HOLD_KD = 0.06  # ... per m/s of climb
# While the campaign drives the vehicle its ground-station failsafe is on and lands it from
# every mode the campaign flies (what that takes differs per autopilot: its profile's
# ``flight_failsafe``). A vehicle far faster than real time counts FS_GCS_TIMEOUT in its
# own time, so besides the heartbeat once a wall second the runner sends one this often in
# vehicle time.
HEARTBEAT_VEHICLE_S = 0.5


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


def _software() -> dict[str, str]:
    import numpy
    import pymavlink
    import scipy

    return {
        "hexagcs": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "pymavlink": getattr(pymavlink, "__version__", "?"),
    }


class Manifest:
    """The campaign directory's record, saved atomically after every change."""

    def __init__(self, out_dir: Path, mission: Mission, resume: bool) -> None:
        self.path = out_dir / MANIFEST
        if self.path.exists():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise FileFormatError(f"{self.path}: unreadable manifest ({exc})") from None
            if not resume:
                raise FileFormatError(
                    f"{out_dir} already holds a campaign ({old.get('status', '?')}); "
                    "use --resume to continue it or choose another --out"
                )
            if old.get("mission", {}).get("name") != mission.name:
                raise FileFormatError(
                    f"{out_dir} holds mission {old['mission'].get('name')!r}, not {mission.name!r}"
                )
            self.data = old
        else:
            if resume:
                raise FileFormatError(f"{out_dir}: nothing to resume (no {MANIFEST})")
            self.data = {
                "format": MANIFEST_FORMAT,
                "status": "new",
                "mission": {
                    "name": mission.name,
                    "file": str(mission.source),
                    "text": mission.text,
                },
                "software": _software(),
                "seed": mission.seed,
                "flights": [],
                "done": [],
                "datasets": [],
                "timings": {},
                "restore": {},
            }
        out_dir.mkdir(parents=True, exist_ok=True)

    def save(self) -> None:
        atomic_write_text(self.path, jsontext.dumps(self.data, indent=1) + "\n")

    @property
    def done(self) -> list[str]:
        return self.data["done"]


class Runner:
    """Flies one mission against one vehicle connection."""

    def __init__(self, mission: Mission, out_dir: Path, opts: Options) -> None:
        self.mission = mission
        self.out = Path(out_dir)
        self.opts = opts
        self.path = opts.path or mission.path
        self.manifest = Manifest(self.out, mission, opts.resume)
        self.vehicle: Vehicle | None = None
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

    # -- reporting ------------------------------------------------------------------------
    def _report(self, phase: str, man: str = "", done: float = 0.0, total: float = 0.0) -> None:
        if self.opts.progress is None or self.vehicle is None:
            return
        t = self.vehicle.telemetry
        self.opts.progress(
            Progress(
                phase=phase,
                manoeuvre=man,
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
        address = self.opts.address
        if address is None:
            seed = self.opts.seed if self.opts.seed is not None else self.mission.seed
            self.sitl = LocalSitl(
                speedup=self.opts.speedup, state_dir=self.out / "vehicle", seed=seed + n - 1
            )
            self.sitl.start()
            address = await self.sitl.wait_ready()
        self.vehicle = await connect(address, timeout=15.0, tlog_path=tlog)
        self.manifest.data["vehicle"] = {
            "address": address if self.opts.address else "local hexa-sitl",
            "speedup": self.opts.speedup if self.opts.address is None else None,
            "system": self.vehicle.target_system,
        }
        self.flight = {"log": None, "tlog": tlog.name, "windows": [], "number": n}

    async def _close(self) -> None:
        if self.vehicle is not None:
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
        if t.heartbeat_age > LINK_LOST_S:
            return f"link lost (no heartbeat for {t.heartbeat_age:.1f} s)"
        if t.mode_name == "LAND" and not self._landing:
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
        self.params.update(wanted)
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

    @staticmethod
    def _sid_groups(profile, m: Manoeuvre) -> list[dict[str, float]]:
        """The System ID parameter groups of ``m`` where it is flown onboard, else none."""
        if not profile.sid_axes or profile.sid_problems(m):
            return []
        return profile.sid_param_groups(m)

    async def _record_originals(self, names) -> None:
        """Put the vehicle's values of ``names`` not yet recorded into ``restore`` (read
        from the vehicle where the list fetched before the flight lacked them)."""
        pending = self.manifest.data.setdefault("restore", {})
        new = [n for n in names if n not in pending]
        if not new:
            return
        for name in new:
            value = self.params.get(name)
            if value is None:
                value = await self.vehicle.param.get(name)
            pending[name] = float(value)
        self.manifest.save()

    async def _note_logs_before(self) -> None:
        # The flight's log is the first one after these: found by --resume even when the
        # ground station died before it could note the log's id.
        try:
            entries = await self.vehicle.logs.list()
        except HexaError:
            return
        self.flight["logs_before"] = max((e.id for e in entries), default=0)

    async def _take_off(self) -> None:
        v = self.vehicle
        t = v.telemetry
        self._report("take-off")
        sticks = v.manual.sticks
        sticks.spring_s = None
        sticks.set(roll=0, pitch=0, yaw=0, throttle=0.5)
        rate = PILOT_RATE_HZ if self.path == "pilot" else KEEPALIVE_HZ
        v.manual.start(rate_hz=rate, vehicle_time=True, on_send=self._on_stick_send)
        await v.action.set_mode("ALT_HOLD")
        target = self.mission.altitude_m
        climb_s = target / 1.0 + 5.0
        for attempt in range(1, TAKEOFF_ATTEMPTS + 1):
            await v.arm(progress=self._on_ready_progress)
            # Climb at once: the stick may not be above mid while arming (as ArduPilot),
            # and an armed vehicle left at idle on the ground disarms after DISARM_DELAY
            # of vehicle time, a few milliseconds of wall time at --speedup max.
            sticks.set(throttle=0.85)
            v.manual.send_once()
            self._t_arm = t.vehicle_time_s()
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
        self._report("settle")
        await self._sleep_vehicle(self.mission.settle_s, "settle")
        # The climb overshoots the target height; an excitation that starts while the
        # altitude loop still brakes it is flown on a throttle transient.
        end = t.vehicle_time_s() + SETTLE_MAX_S
        await self._watch(
            lambda: abs(t.climb) < SETTLED_CLIMB or t.vehicle_time_s() >= end,
            SETTLE_MAX_S,
            "settle",
        )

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
                await v.action.set_mode("LOITER")
                return
            except RefusedError as exc:
                if t.vehicle_time_s() >= end:
                    self.manifest.data.setdefault("events", []).append(
                        f"LOITER refused ({exc}): position held with the sticks in ALT_HOLD"
                    )
                    self._holding = True
                    return
            await self._sleep_vehicle(1.0, "waiting for a position")

    def _on_ready_progress(self, state) -> None:
        self._report("pre-arm: " + ("ready" if state.ready else "; ".join(state.problems)))

    # The pilot path: the stick signal of the running manoeuvre, plus a slow position loop
    # so a long sweep does not wander off (the onboard path holds position onboard).
    _pilot: tuple[Manoeuvre, float | None, np.ndarray, float] | None = None
    _pilot_start_us: int | None = None

    def _on_stick_send(self, sticks, _t: float) -> None:
        if self.vehicle is None:
            return
        now = self.vehicle.telemetry.vehicle_time_s()
        if now - self._hb_sent >= HEARTBEAT_VEHICLE_S or now < self._hb_sent:
            self.vehicle.send_heartbeat()
            self._hb_sent = now
        if self._manual_thr is not None:
            self._manual_throttle_sticks(sticks)
            if self._pilot is None:
                return
        if self._pilot is None:
            tel = self.vehicle.telemetry
            if tel.armed and tel.throttle > 0 and abs(tel.climb) < SETTLED_CLIMB * 3:
                self._hover_samples.append(tel.throttle / 100.0)
                del self._hover_samples[: -4 * HOVER_SAMPLES]
            if self._holding:
                corr_r, corr_p = self._position_correction()
                sticks.set(roll=corr_r, pitch=corr_p, yaw=0.0)
            return
        m, t0, sig, rate = self._pilot
        tel = self.vehicle.telemetry
        now = tel.vehicle_time_s()
        if t0 is None:
            # The signal starts with its first stick sent, not when it was asked for: at a
            # high --speedup a mode change's round trip alone is seconds of vehicle time.
            t0 = now
            self._pilot = (m, t0, sig, rate)
            self._pilot_start_us = tel.time_boot_ms * 1000
        if self._last_send is not None:
            self._stick_gap = max(self._stick_gap, now - self._last_send)
        self._last_send = now
        k = int((now - t0) * rate)
        value = float(sig[k]) if 0 <= k < len(sig) else 0.0
        profile = self.vehicle.profile
        stick = mv.stick_value(m, value, self.params, profile)
        if mv.flies_in_rate_mode(m, profile):
            # Body-rate sticks (ACRO): only the excited axis moves; a position loop on
            # them would command rates of its own into the step.
            rates = {ax: profile.rate_stick(ax, 0.0, self.params) for ax in mv.STICK_INDEX}
            rates[m.axis] = stick
            sticks.set(roll=rates["roll"], pitch=rates["pitch"], yaw=rates["yaw"])
            return
        corr_r, corr_p = self._position_correction()
        # The correction acts on the excited axis too: it is slow enough to leave the
        # excited band alone and removes the drift a sweep's first period starts.
        roll = corr_r + (stick if m.axis == "roll" else 0.0)
        pitch = corr_p + (stick if m.axis == "pitch" else 0.0)
        yaw = stick if m.axis == "yaw" else 0.0
        sticks.set(roll=roll, pitch=pitch, yaw=yaw)

    def _position_correction(self) -> tuple[float, float]:
        if not self.mission.position_hold:
            return 0.0, 0.0
        tel = self.vehicle.telemetry
        pos = tel.position
        kp, kv = 0.3, 0.6  # a loop well below the excited band
        an = kv * (kp * (self.start_ne[0] - pos.x) - pos.vx)
        ae = kv * (kp * (self.start_ne[1] - pos.y) - pos.vy)
        yaw = tel.attitude.yaw
        a_fwd = math.cos(yaw) * an + math.sin(yaw) * ae
        a_right = -math.sin(yaw) * an + math.cos(yaw) * ae
        full = math.radians(self.vehicle.profile.angle_max_deg(self.params))
        lim = math.radians(10.0) / full
        roll = max(min(math.atan(a_right / 9.81) / full, lim), -lim)
        pitch = max(min(-math.atan(a_fwd / 9.81) / full, lim), -lim)
        return roll, pitch

    async def _fly_onboard(self, m: Manoeuvre) -> Window:
        v = self.vehicle
        t = v.telemetry
        profile = v.profile
        for group in profile.sid_param_groups(m):
            await self._record_originals(group)
            report = await v.param.upload(group)
            if not report.ok:
                raise report.error(f"{m.name}: excitation parameters not set")
        hover_mode = t.mode_name
        if hover_mode not in profile.systemid_from:
            entry = profile.systemid_from[0]
            if entry in profile.manual_throttle_modes:
                await self._begin_manual_throttle(m)
            await v.action.set_mode(entry)
        # Windows are marked with reported vehicle time, never extrapolated: the log
        # snaps them to the excitation it recorded, as long as they overlap it.
        start_us = t.time_boot_ms * 1000
        seq0 = t.text_seq
        total = profile.sid_length_s(m)
        stopped: list[str] = []
        done_text: list[str] = []
        texts_read = [seq0]

        def finished() -> bool:
            elapsed = t.vehicle_time_s() - start_us * 1e-6
            self._report("manoeuvre", m.name, elapsed, total)
            if t.text_seq != texts_read[0]:  # only when a text came: checked per message
                for x in t.texts_since(texts_read[0]):
                    if x.text.startswith(profile.systemid_end_texts):
                        stopped.append(x.text)
                    elif profile.systemid_finished_text and x.text.startswith(
                        profile.systemid_finished_text
                    ):
                        done_text.append(x.text)
                texts_read[0] = t.text_seq
            over = elapsed >= total or bool(stopped) or bool(done_text)
            if not profile.systemid_leaves_itself:
                return over
            # Until a heartbeat reports SYSTEMID the mode still reads as the one before;
            # the excitation cannot end before its length has passed, unless the vehicle
            # says it stopped it (SID_ANG_ERR: the attitude got away).
            return over and t.mode_name != "SYSTEMID"

        try:
            await v.action.set_mode("SYSTEMID")
            await self._watch(finished, total + 2.0, m.name)
            end_us = t.time_boot_ms * 1000
        finally:
            if t.mode_name != hover_mode and t.armed:
                # Back to the altitude-holding hover (the mode stays in SYSTEMID when done);
                # after an abort the landing that follows takes over either way.
                with contextlib.suppress(HexaError):
                    await v.action.set_mode(hover_mode)
            self._end_manual_throttle()
        if stopped:
            flown = (end_us - start_us) * 1e-6
            self.manifest.data.setdefault("events", []).append(
                f"{m.name}: cut short by the vehicle after about {flown:.0f} s of {total:g} s "
                f"({stopped[0]}); its dataset holds what was flown"
            )
        return Window(m, start_us, end_us)

    # Manual throttle (ArduCopter's SYSTEMID is entered from STABILIZE): the runner flies
    # the throttle stick at the hover throttle and holds height and position with slow
    # stick loops, as a pilot would; the vehicle holds neither in these modes.
    _manual_thr: tuple[float, float, Manoeuvre] | None = None  # (hover 0…1, height, manoeuvre)
    _hover_samples: list[float] = []

    async def _begin_manual_throttle(self, m: Manoeuvre) -> None:
        v = self.vehicle
        profile = v.profile
        if profile.hover_throttle_param:
            # The hover throttle is learnt in flight; the stick curve uses the learnt value.
            with contextlib.suppress(HexaError):
                name = profile.hover_throttle_param
                self.params[name] = await v.param.get(name)
        samples = self._hover_samples[-HOVER_SAMPLES:]
        measured = float(np.median(samples)) if samples else None
        hover = profile.hover_throttle(measured, self.params)
        self.flight.setdefault("hover_throttle", []).append(round(hover, 4))
        self._manual_thr = (hover, v.telemetry.altitude, m)
        self._on_stick_send(v.manual.sticks, 0.0)
        v.manual.send_once()

    def _end_manual_throttle(self) -> None:
        if self._manual_thr is None:
            return
        self._manual_thr = None
        if self.vehicle is not None:
            self.vehicle.manual.sticks.set(roll=0.0, pitch=0.0, throttle=0.5)

    def _manual_throttle_sticks(self, sticks) -> None:
        hover, height, m = self._manual_thr
        tel = self.vehicle.telemetry
        thr = hover
        if m.axis != "thrust":  # a thrust excitation must not be fought
            thr += HOLD_KP * (height - tel.altitude) - HOLD_KD * tel.climb
        stick = self.vehicle.profile.throttle_stick_for(thr, self.params)
        roll, pitch = self._position_correction()
        sticks.set(roll=roll, pitch=pitch, throttle=stick)

    async def _fly_pilot(self, m: Manoeuvre) -> Window:
        v = self.vehicle
        t = v.telemetry
        rate = PILOT_RATE_HZ
        n = int(math.ceil(m.length_s * rate)) + 1
        rng = np.random.default_rng(self.mission.seed * 1000 + len(self.manifest.done))
        sig = mv.signal(m, np.arange(n) / rate, rng)
        hover_mode = t.mode_name
        rate_mode = mv.flies_in_rate_mode(m, v.profile)
        if rate_mode:
            # A rate reference is flown in the autopilot's rate mode (ACRO), whose throttle
            # is the pilot's: the runner holds the height on the throttle stick.
            await self._begin_manual_throttle(m)
            try:
                await v.action.set_mode(v.profile.pilot_rate_mode)
            except HexaError:
                self._end_manual_throttle()
                raise
        self._last_send, self._stick_gap = None, 0.0
        self._pilot_start_us = None
        self._pilot = (m, None, sig, rate)  # its start: the first stick sent
        try:

            def finished() -> bool:
                # Over once the vehicle has reported the end, not when extrapolated to it.
                t0 = self._pilot[1] if self._pilot is not None else None
                if t0 is None:
                    return False
                now = t.time_boot_ms / 1000.0
                self._report("manoeuvre", m.name, now - t0, m.length_s)
                return now >= t0 + m.length_s

            await self._watch(finished, m.length_s, m.name)
            start_us = self._pilot_start_us
        finally:
            self._pilot = None
            self.vehicle.manual.sticks.set(roll=0, pitch=0, yaw=0)
            if rate_mode:
                if t.mode_name != hover_mode and t.armed:
                    # Back to the hover, which levels the vehicle the step left tilted.
                    with contextlib.suppress(HexaError):
                        await v.action.set_mode(hover_mode)
                self._end_manual_throttle()
        self._note_stick_gap(m)
        return Window(m, start_us, t.time_boot_ms * 1000)

    def _note_stick_gap(self, m: Manoeuvre) -> None:
        # At a high --speedup a stalled ground station holds one stick value for a long
        # stretch of vehicle time: the vehicle flew a different input than planned (the
        # log still records what it flew, so the datasets stay right; the drift may not).
        gap = self._stick_gap
        if gap * PILOT_RATE_HZ > LATE_STICKS:
            self.manifest.data.setdefault("events", []).append(
                f"{m.name}: the stick stream paused for {gap * 1000:.0f} ms of vehicle time "
                f"(planned {1000 / PILOT_RATE_HZ:.0f} ms); a lower --speedup keeps it steady"
            )

    async def _await_steady(self) -> None:
        """Stretch a pilot-path gap until the vehicle hovers level and still.

        The default rate loops settle an attitude slowly; a manoeuvre that starts while the
        last one still tilts the vehicle carries that drift on, and the two add up.
        """
        t = self.vehicle.telemetry

        def steady() -> bool:
            pos, att = t.position, t.attitude
            return (
                math.hypot(pos.vx, pos.vy) < STEADY_SPEED
                and abs(att.roll) < STEADY_TILT
                and abs(att.pitch) < STEADY_TILT
            )

        end = t.vehicle_time_s() + STEADY_MAX_S
        await self._watch(lambda: steady() or t.vehicle_time_s() >= end, STEADY_MAX_S, "gap")

    async def _land(self) -> None:
        v = self.vehicle
        t = v.telemetry
        self._report("landing")
        self._holding = False
        self._landing = True
        with contextlib.suppress(HexaError):
            await v.action.set_mode("LAND")
        await t.wait_for(lambda tt: not tt.armed, self._timeout(60.0))
        await v.manual.stop()
        await self._restore_params()

    async def _restore_params(self) -> None:
        """Put the values in the manifest's ``restore`` back, on a vehicle on the ground.

        Each value leaves the record once the vehicle has confirmed it; what could not be
        set stays there for the next try (``--resume``).
        """
        pending = self.manifest.data.get("restore") or {}
        v = self.vehicle
        if not pending or v is None or v.telemetry.armed:
            return
        # In two steps: parameters that hide others (SID_AXIS) last, once those are back.
        last = set(v.profile.restore_last)
        back: dict[str, float] = {}
        gone: list[str] = []
        for step in (
            {n: x for n, x in pending.items() if n not in last},
            {n: x for n, x in pending.items() if n in last},
        ):
            if not step:
                continue
            try:
                report = await v.param.upload(step)
            except HexaError:
                return
            for e in report.entries:
                if e.status in ("set", "unchanged"):
                    back[e.name] = e.new
                elif e.status == "refused" and e.old is None:
                    gone.append(e.name)  # hidden again (its enable parameter is off)
        if gone:
            self.manifest.data.setdefault("events", []).append(
                f"{', '.join(gone)}: hidden by the vehicle now, not restored"
            )
        done = set(back) | set(gone)
        self.manifest.data["restore"] = {n: x for n, x in pending.items() if n not in done}
        self.manifest.data.setdefault("restored", {}).update(back)  # a record, not a warning
        self.manifest.save()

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
            await v.action.set_mode("LAND")
            await v.telemetry.wait_for(lambda tt: not tt.armed, self._timeout(60.0))
            await self._restore_params()

    async def _download(self) -> Path | None:
        """Download this flight's log, if it armed (and so started one)."""
        if "armed_utc" not in self.flight:
            return None
        v = self.vehicle
        if v.profile.log_settle_s > 0:
            # Written on after disarming: download it once it stopped growing.
            try:
                entry = await v.logs.settled(None, v.profile.log_settle_s)
            except NoVehicleError as exc:
                if "no log" in str(exc):
                    return None
                raise
            entries = [entry]
        else:
            entries = await v.logs.list()
            entry = self._find_log(self.flight, entries)
            if entry is None:
                return None
        self.flight["log_id"] = entry.id  # known before the download: --resume fetches it
        self.manifest.save()
        return await self._download_flight_log(self.flight, entries)

    async def _download_flight_log(self, flight: dict[str, Any], entries: list) -> Path:
        entry = next((e for e in entries if e.id == flight["log_id"]), None)
        if entry is None:
            raise HexaError(f"the vehicle no longer has log {flight['log_id']}")
        path = self.out / f"flight{flight['number']}.bin"
        self._report("log download", done=0.0, total=entry.size)

        def progress(p) -> None:
            self._report("log download", done=float(p.done), total=float(p.total))

        for attempt in range(1, DOWNLOAD_ATTEMPTS + 1):
            try:
                await self.vehicle.logs.download(entry.id, path, entry=entry, progress=progress)
                break
            except NoVehicleError:
                # A stalled transfer keeps what came (NAME.part): the next try resumes.
                if attempt == DOWNLOAD_ATTEMPTS:
                    raise
        flight["log"] = path.name
        return path

    def _find_log(self, flight: dict[str, Any], entries: list) -> Any:
        """The vehicle's log of ``flight`` (a LogEntry), or None when it has none.

        By the id noted at the landing when there is one; otherwise the first log after
        those on the vehicle before the flight (``logs_before``) and before the next
        flight's, not claimed by another flight; for records without ``logs_before`` the
        first log written since the flight armed.
        """
        if flight.get("log_id") is not None:
            return next((e for e in entries if e.id == flight["log_id"]), None)
        if "armed_utc" not in flight:
            return None  # never armed: no log of its own
        flights = self.manifest.data["flights"]
        claimed = {f.get("log_id") for f in flights if f is not flight}
        free = [e for e in entries if e.id not in claimed and e.size > 0]
        if flight.get("logs_before") is not None:
            free = [e for e in free if e.id > flight["logs_before"]]
        else:
            free = [e for e in free if e.time_utc >= int(flight["armed_utc"])]
        k = next(i for i, f in enumerate(flights) if f is flight)
        later = [f["logs_before"] for f in flights[k + 1 :] if f.get("logs_before") is not None]
        if later:
            free = [e for e in free if e.id <= min(later)]
        return min(free, key=lambda e: e.id, default=None)

    def _flights_without_log(self) -> list[dict[str, Any]]:
        """Earlier flights that flew manoeuvres (or noted a log id) but hold no log."""
        return [
            f
            for f in self.manifest.data["flights"]
            if not f.get("log")
            and not f.get("log_lost")
            and (f.get("log_id") is not None or f.get("windows"))
        ]

    async def _fetch_missing_logs(self) -> None:
        """Download the logs of earlier flights that have none (``--resume``).

        A flight whose log the vehicle no longer has gives its manoeuvres back to the
        schedule: they are flown again rather than left without datasets.
        """
        missing = self._flights_without_log()
        if not missing:
            return
        entries = await self.vehicle.logs.list()
        for flight in missing:
            entry = self._find_log(flight, entries)
            if entry is None:
                self._fly_again(flight)
            else:
                flight["log_id"] = entry.id
                await self._download_flight_log(flight, entries)
            self.manifest.save()

    def _fly_again(self, flight: dict[str, Any]) -> None:
        names = [w["manoeuvre"] for w in flight.get("windows", [])]
        flight["log_lost"] = True
        done = self.manifest.done
        done[:] = [n for n in done if n not in names]
        self.manifest.data.setdefault("events", []).append(
            f"flight {flight['number']}: the vehicle has no log of it; "
            f"flying {', '.join(names) or 'nothing'} again"
        )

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
                await task(self)
            for i, (man, _start) in enumerate(todo if task is None else []):
                if self.opts.stop_after is not None and i >= self.opts.stop_after:
                    status, reason = "interrupted", f"stopped after {i} manoeuvre(s) as asked"
                    break
                w0 = time.monotonic()
                win = (
                    await self._fly_onboard(man)
                    if self.path == "onboard"
                    else await self._fly_pilot(man)
                )
                self.flight["windows"].append(
                    {
                        "manoeuvre": man.name,
                        "start_us": win.start_us,
                        "end_us": win.end_us,
                        "wall_s": round(time.monotonic() - w0, 3),
                        **(
                            {"stick_gap_ms": round(self._stick_gap * 1000.0, 1)}
                            if self.path == "pilot"
                            else {}
                        ),
                    }
                )
                m.done.append(man.name)
                self.flight["drift_m"] = round(self.max_drift, 2)
                m.save()
                self._report("gap")
                await self._sleep_vehicle(self.mission.gap_s, "gap")
                if self.path == "pilot" and self.mission.position_hold:
                    await self._await_steady()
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
        windows_by_log: list[tuple[Path, list[Window]]] = []
        by_name = {x.name: x for x in self.mission.manoeuvres}
        for f in m.data["flights"]:
            if not f.get("log"):
                continue
            wins = [
                Window(by_name[w["manoeuvre"]], w["start_us"], w["end_us"])
                for w in f["windows"]
                if w["manoeuvre"] in by_name
            ]
            if wins:
                windows_by_log.append((self.out / f["log"], wins))
        datasets: list[dict] = []
        profile = manifest_profile(m.data)
        out_max = profile.output_limit(m.data.get("parameters", {}))
        signals = profile.log_signals()
        for log, wins in windows_by_log:
            datasets += write_datasets(
                log, wins, self.mission, self.out / "datasets", out_max, signals
            )
        m.data["datasets"] = datasets
        m.data["warnings"] = saturation_warnings(datasets, out_max, SATURATED_WARN)
        m.save()
        t = m.data.get("timings", {})
        return CampaignResult(self.out, m.data, t.get("wall_s", 0.0), t.get("sim_s", 0.0), datasets)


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
    """Fly ``mission`` and fill ``out_dir``; see the module docstring."""
    return await Runner(mission, out_dir, opts or Options()).run()
