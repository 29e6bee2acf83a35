"""A campaign fitted to the vehicle that flies it: a mixin of the runner.

After the settle the runner measures the hover (:meth:`FittedFlight._measure_hover`) and
fits the flight to it (:meth:`FittedFlight._fit_to_vehicle`: amplitudes by the thrust left,
a hover that is not steady refused, the excitation's position hold against the wind, by
:mod:`hexagcs.campaigns.amplitude`); it flies each manoeuvre at this vehicle's amplitude,
again smaller when it was stopped (:meth:`FittedFlight._fly_fitted`), and brings the
vehicle back over the held position between manoeuvres (:meth:`FittedFlight._recentre`).
Uses the runner's vehicle, mission, manifest, options and watch.
"""

from __future__ import annotations

import dataclasses
import math

from hexagcs.campaigns.amplitude import after_guard, headroom_scale, hover_figures, hover_problem
from hexagcs.campaigns.datasets import Window
from hexagcs.campaigns.mission import Manoeuvre

HOVER_MEASURE_S = 3.0  # vehicle s of hover the thrust left and the wind are measured over
HOVER_WINDOWS = 3  # such windows at most, while the hover is not steady
ON_GROUND_M = 0.3  # height below which a vehicle between manoeuvres is on the ground
RECENTRE_S = 30.0  # vehicle s of LOITER at most, between manoeuvres, to come back over the start
RECENTRE_SHARE = 0.1  # of the drift limit (at least RECENTRE_MIN_M): close enough to the start
RECENTRE_MIN_M = 2.0
RECENTRE_STICK = 0.4  # largest share of full stick the re-centring moves the target with


class FittedFlight:
    """The runner's fitting to the vehicle (see the module docstring)."""

    def _init_fitting(self) -> None:
        self.hold_ne = (0.0, 0.0)  # where the hover mode began to hold the position
        # (throttle 0…1, climb m/s, roll rad, pitch rad) at each stick send of the settle
        self._settle_samples: list[tuple[float, float, float, float]] = []
        self._settling = False
        self._recentring = False  # steering the position mode's target back with the sticks
        self._flying = False  # the take-off is over: a disarm from here is the vehicle's own
        #: Factor on every amplitude (the thrust left above the hover), and per axis
        #: (halved each time the vehicle's guard stopped one of its manoeuvres).
        self._amp_scale = 1.0
        self._axis_scale: dict[str, float] = {}
        self._stopped_by_vehicle = ""  # the text of the vehicle's stop of the last manoeuvre

    def _own_disarm(self) -> str:
        """Why the campaign stops on a vehicle that disarmed by itself in flight."""
        t = self.vehicle.telemetry
        said = [x.text for x in t.texts_since(self._armed_text_seq)][-3:]
        return (
            "the vehicle disarmed by itself"
            + (f" ({'; '.join(x.strip() for x in said)})" if said else "")
            + ": it came down (an excitation too large for the thrust it has left, or "
            "its altitude hold let go); nothing more is flown"
        )

    async def _measure_hover(self) -> list[tuple[float, float, float, float]]:
        """The hover's throttle, climb and attitude over :data:`HOVER_MEASURE_S`, measured
        again (:data:`HOVER_WINDOWS` times at most) while it is not steady: a short settle
        may still hold the climb's overshoot, an oscillating altitude hold never settles."""
        samples: list[tuple[float, float, float, float]] = []
        for _ in range(HOVER_WINDOWS):
            self._settle_samples = []
            self._settling = True
            try:
                await self._sleep_vehicle(HOVER_MEASURE_S, "measuring the hover")
            finally:
                self._settling = False
            samples = list(self._settle_samples)
            if not hover_problem([s[0] for s in samples], [s[1] for s in samples]):
                break
        return samples

    async def _fit_to_vehicle(self, samples: list[tuple[float, float, float, float]]) -> None:
        """Amplitudes and position hold from the hover just flown (``samples``: its
        throttle 0…1, climb m/s, roll and pitch rad; :mod:`hexagcs.campaigns.amplitude`).

        Raises :class:`CampaignAborted` (the runner lands) when the vehicle has almost no
        thrust left above its hover or its hover is not steady.
        """
        from hexagcs.campaigns.runner import CampaignAborted

        if not samples:
            return
        profile = self.vehicle.profile
        throttle = [s[0] for s in samples]
        hover = float(sorted(throttle)[len(throttle) // 2])
        headroom = profile.thrust_headroom(hover)
        scale = headroom_scale(headroom)
        self.flight["hover_throttle_pct"] = round(100.0 * hover, 1)
        self.flight["thrust_headroom_pct"] = round(100.0 * headroom, 1)
        events = self.manifest.data.setdefault("events", [])
        if scale <= 0.0:
            raise CampaignAborted(
                f"hover: the vehicle hovers at {100 * hover:.0f} % throttle, {100 * headroom:.0f} % "
                "of its rotors' range left to turn with: too heavy for its motors and battery "
                "to be excited (lighten it, or fly it on a fuller or larger battery)"
            )
        climb = [s[1] for s in samples]
        figures = hover_figures(throttle, climb)
        if figures is not None:
            self.flight["hover_throttle_p10_p90_pct"] = [round(100 * x, 1) for x in figures[:2]]
            self.flight["hover_climb_p90_ms"] = round(figures[2], 3)
        why = hover_problem(throttle, climb)
        if why:
            raise CampaignAborted(f"hover: {why}")
        self.flight["amplitude_scale"] = round(scale, 3)
        if scale < 1.0:
            self._amp_scale = scale
            events.append(
                f"amplitudes at {100 * scale:.0f} % of the mission's: the vehicle hovers at "
                f"{100 * hover:.0f} % throttle, {100 * headroom:.0f} % of its rotors' range left"
            )
        if self.path != "onboard":
            return
        roll = sum(s[2] for s in samples) / len(samples)
        pitch = sum(s[3] for s in samples) / len(samples)
        lean = math.atan(math.hypot(math.tan(roll), math.tan(pitch)))
        self.flight["hover_lean_deg"] = round(math.degrees(lean), 2)
        hold = profile.excitation_hold(self.params, lean, self.mission.max_drift_m)
        await self._set_hold(hold, f"hover lean {math.degrees(lean):.1f}° (wind)")

    async def _set_hold(self, hold: dict[str, float], why: str) -> None:
        """Set the excitation's position hold ``hold`` (its values before recorded for the
        restore) and say ``why`` in the events."""
        if not hold:
            return
        await self._record_originals(hold)
        report = await self.vehicle.param.upload(hold)
        if report.ok:
            self.params.update(hold)
            self.manifest.data.setdefault("events", []).append(
                f"{why}: the excitation's position hold "
                + ", ".join(f"{n} {x:g}" for n, x in hold.items())
                + f", to stay within {self.mission.max_drift_m:g} m"
            )

    async def _recentre(self) -> None:
        """Between manoeuvres, hover in the position mode until the vehicle is back near
        where that mode began to hold it (:data:`RECENTRE_S` at most): in wind an
        excitation's slower position hold lets it drift downwind, and the next one would
        start from there."""
        t = self.vehicle.telemetry

        def off() -> float:
            pos = t.position
            return math.hypot(pos.x - self.hold_ne[0], pos.y - self.hold_ne[1])

        near = max(RECENTRE_SHARE * self.mission.max_drift_m, RECENTRE_MIN_M)
        if off() <= near:
            return
        self._report("re-centring")
        end = t.vehicle_time_s() + RECENTRE_S
        # The sticks move the position mode's target (a long sweep may have dragged it on
        # its leash): towards the held position, until the vehicle is near it.
        self._recentring = True
        try:
            await self._watch(
                lambda: off() <= near or t.vehicle_time_s() >= end, RECENTRE_S, "re-centring"
            )
        finally:
            self._recentring = False
            self.vehicle.manual.sticks.set(roll=0.0, pitch=0.0, yaw=0.0)
        if off() > near:
            self.manifest.data.setdefault("events", []).append(
                f"re-centring: still {off():.1f} m from the held position after "
                f"{RECENTRE_S:g} s of {t.mode_name}; flying on from there"
            )

    def _recentre_sticks(self) -> dict[str, float]:
        """Roll and pitch sticks that move the position mode's target towards the held
        position: a share of full stick growing with the distance (:data:`RECENTRE_STICK`
        at most), in the body frame (pitch forward is negative)."""
        t = self.vehicle.telemetry
        pos = t.position
        dn, de = self.hold_ne[0] - pos.x, self.hold_ne[1] - pos.y
        d = math.hypot(dn, de)
        if d <= 0.0:
            return {"roll": 0.0, "pitch": 0.0}
        k = min(RECENTRE_STICK, 0.05 * d) / d
        yaw = t.attitude.yaw
        fwd = math.cos(yaw) * dn + math.sin(yaw) * de
        right = -math.sin(yaw) * dn + math.cos(yaw) * de
        return {"roll": k * right, "pitch": -k * fwd}

    def _scaled(self, m: Manoeuvre) -> Manoeuvre:
        """``m`` at the amplitude this vehicle flies it (:meth:`_fit_to_vehicle`, and the
        halving after its guard stopped one of the axis's manoeuvres)."""
        scale = self._amp_scale * self._axis_scale.get(m.axis, 1.0)
        if scale >= 1.0:
            return m
        return dataclasses.replace(m, amplitude=round(m.amplitude * scale, 3))

    async def _fly_fitted(self, man: Manoeuvre, group: list[Manoeuvre]) -> Window:
        """Fly ``man`` (with ``group``) at this vehicle's amplitude; again smaller while
        the vehicle's guard stops it and it still flies (:func:`after_guard`)."""
        from hexagcs.campaigns.runner import CampaignAborted

        t = self.vehicle.telemetry
        retries = 0
        while True:
            if not t.armed or t.altitude < ON_GROUND_M:
                state = "not armed" if not t.armed else f"on the ground ({t.altitude:.1f} m)"
                raise CampaignAborted(
                    f"before {man.name}: the vehicle is {state}, mode {t.mode_name}; "
                    "nothing is flown on the ground"
                )
            self._stopped_by_vehicle = ""
            flown = self._scaled(man)
            if self.path == "onboard":
                win = await self._fly_onboard(flown)
            else:
                win = await self._fly_pilot(flown, tuple(self._scaled(x) for x in group[1:]))
            stop = self._stopped_by_vehicle
            scale = self._axis_scale.get(man.axis, 1.0)
            again = after_guard(scale, retries) if stop else None
            if again is None:
                return dataclasses.replace(win, manoeuvre=man)
            self._axis_scale[man.axis] = again
            retries += 1
            self.manifest.data.setdefault("events", []).append(
                f"{man.name}: flown again at amplitude {self._scaled(man).amplitude:g} after "
                f"it was stopped at {flown.amplitude:g} ({stop}); the {man.axis} axis's "
                "later manoeuvres are flown as small"
            )
            self.manifest.save()
            self._report("gap")
            await self._sleep_vehicle(self.mission.gap_s, "gap")
