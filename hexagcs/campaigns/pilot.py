"""The pilot path of a campaign: manoeuvres flown with the sticks (RC override), the
manual-throttle hold that keeps the height in STABILIZE or ACRO, the slow position loop
on the sticks, and the stick stream's heartbeat in vehicle time.

:class:`PilotPath` is one part of :class:`hexagcs.campaigns.runner.Runner` (which holds
the vehicle, the mission and the parameters it reads).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from hexagcs.campaigns import manoeuvres as mv
from hexagcs.campaigns.datasets import Window
from hexagcs.campaigns.mission import Manoeuvre
from hexagcs.errors import HexaError, RefusedError

SETTLED_CLIMB = 0.1  # m/s: the height is steady enough to start a manoeuvre
PILOT_RATE_HZ = 50.0  # RC override rate of the pilot path, in vehicle time
STEADY_SPEED = 0.3  # m/s horizontal: the pilot path starts a manoeuvre from a steady hover
STEADY_TILT = math.radians(3.0)  # ... level within this
STEADY_MAX_S = 8.0  # vehicle seconds a gap may be stretched to reach that
LATE_STICKS = 5  # stick periods between two sends beyond which the stream fell behind
HOVER_SAMPLES = 50  # last throttle reports of the hover whose median is the hover throttle
# The hover throttle is read over this much steady hover (vehicle s): the throttle of an
# altitude hold that still bounces after take-off swings far both ways (hexa-sitl's Uw
# from -75 to +89 % around 9 %), and reports taken at its turning points, where the climb
# is small, are its extremes. A manual-throttle manoeuvre waits for such a stretch (at
# most STEADY_MAX_S): flown at a throttle far from the hover the vehicle climbs at metres
# a second and its angle loop does not fly as at hover.
HOVER_WINDOW_S = 2.0
STEADY_GAP_S = 0.5  # vehicle s without a report that break such a stretch
HOLD_KP = 0.03  # throttle (0…1) per m of height lost, in manual-throttle modes
HOLD_KD = 0.06  # ... per m/s of climb
# While the campaign drives the vehicle its ground-station failsafe is on and lands it from
# every mode the campaign flies (what that takes differs per autopilot: its profile's
# ``flight_failsafe``). A vehicle far faster than real time counts FS_GCS_TIMEOUT in its
# own time, so besides the heartbeat once a wall second the runner sends one this often in
# vehicle time.
HEARTBEAT_VEHICLE_S = 0.5


class PilotPath:
    """The stick-driven part of a campaign's flight (see the module docstring)."""

    # The pilot path: the stick signal of the running manoeuvre, plus a slow position loop
    # so a long sweep does not wander off (the onboard path holds position onboard).
    _pilot: tuple[Manoeuvre, float | None, np.ndarray, float] | None = None

    _pilot_start_us: int | None = None
    # The manoeuvres of its group flown with it, each with its signal (on the same clock).
    _pilot_with: tuple[tuple[Manoeuvre, np.ndarray], ...] = ()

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
            if tel.armed:
                # Every report, a throttle of 0 too (hexa-sitl reports a negative Uw as 0):
                # the median of a stretch of hover is its middle whatever its extremes do.
                self._hover_samples.append((now, tel.throttle / 100.0, tel.climb))
                del self._hover_samples[: -8 * HOVER_SAMPLES]
            if self._settling and tel.armed:
                a = tel.attitude
                self._settle_samples.append((tel.throttle / 100.0, tel.climb, a.roll, a.pitch))
            if self._holding:
                corr_r, corr_p = self._position_correction()
                sticks.set(roll=corr_r, pitch=corr_p, yaw=0.0)
            elif self._recentring:
                sticks.set(**self._recentre_sticks(), yaw=0.0)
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
            # Body-rate sticks (ACRO): only the excited axes move; a position loop on
            # them would command rates of its own into the step.
            rates = {ax: profile.rate_stick(ax, 0.0, self.params) for ax in mv.STICK_INDEX}
            rates[m.axis] = stick
            for other, other_sig in self._pilot_with:
                v = float(other_sig[k]) if 0 <= k < len(other_sig) else 0.0
                rates[other.axis] = mv.stick_value(other, v, self.params, profile)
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

    def _steady_hover(self) -> list[float] | None:
        """The throttle reports of the last :data:`HOVER_WINDOW_S` of hover when the climb
        stayed within 3 × :data:`SETTLED_CLIMB` all along, else None."""
        s = self._hover_samples
        if not s or s[-1][0] - s[0][0] < HOVER_WINDOW_S:
            return None
        first = next(k for k, x in enumerate(s) if x[0] >= s[-1][0] - HOVER_WINDOW_S)
        window = s[first:]
        # from the report before the window on: none missing for long (not seen steady)
        times = np.array([x[0] for x in s[max(first - 1, 0) :]])
        if times.size > 1 and float(np.max(np.diff(times))) > STEADY_GAP_S:
            return None
        if any(abs(x[2]) >= 3 * SETTLED_CLIMB for x in window):
            return None
        return [x[1] for x in window]

    async def _begin_manual_throttle(self, m: Manoeuvre) -> None:
        v = self.vehicle
        profile = v.profile
        if profile.hover_throttle_param:
            # The hover throttle is learnt in flight; the stick curve uses the learnt value.
            with contextlib.suppress(HexaError):
                name = profile.hover_throttle_param
                self.params[name] = await v.param.get(name)
        t = v.telemetry
        end = t.vehicle_time_s() + STEADY_MAX_S
        await self._watch(
            lambda: self._steady_hover() is not None or t.vehicle_time_s() >= end,
            STEADY_MAX_S,
            f"{m.name}: hover",
        )
        samples = self._steady_hover()
        if samples is None:
            self.manifest.data.setdefault("events", []).append(
                f"{m.name}: the height was not steady for {HOVER_WINDOW_S:g} s within "
                f"{STEADY_MAX_S:g} s; the hover throttle is the median of the last second"
            )
            samples = [x[1] for x in self._hover_samples[-HOVER_SAMPLES:]]
        measured = float(np.median(samples)) if samples else None
        # the next manual-throttle manoeuvre reads a hover of its own, after this one
        self._hover_samples = []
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

    async def _fly_pilot(self, m: Manoeuvre, together: tuple[Manoeuvre, ...] = ()) -> Window:
        """Fly ``m`` with the sticks (and the manoeuvres of its group ``together`` at the
        same time, each on its own axis: rate references in the rate mode only); the
        window of the flight, as long as the longest of them."""
        v = self.vehicle
        t = v.telemetry
        rate = PILOT_RATE_HZ
        length = max(x.length_s for x in (m, *together))
        n = int(math.ceil(length * rate)) + 1
        seeds = self.mission.seed * 1000 + len(self.manifest.done)
        sigs = [
            mv.signal(x, np.arange(n) / rate, np.random.default_rng(seeds + j))
            for j, x in enumerate((m, *together))
        ]
        sig = sigs[0]
        hover_mode = t.mode_name
        manual = mv.manual_mode(m, v.profile, self.mission.manual_angle)
        if together and not mv.flies_in_rate_mode(m, v.profile):
            raise RefusedError(
                f"{m.name}: its group flies rate references at once in a rate mode (ACRO), "
                f"which hexagcs flies on {v.profile.name} for no pilot-path manoeuvre"
            )
        if manual:
            # A rate reference is flown in the autopilot's rate mode (ACRO), an angle
            # reference of a manual_angle mission in its angle mode (STABILIZE); their
            # throttle is the pilot's: the runner holds the height on the throttle stick.
            await self._begin_manual_throttle(m)
            try:
                await v.action.set_mode(manual)
            except HexaError:
                self._end_manual_throttle()
                raise
        self._last_send, self._stick_gap = None, 0.0
        self._pilot_start_us = None
        self._pilot_with = tuple(zip(together, sigs[1:], strict=True))
        self._pilot = (m, None, sig, rate)  # its start: the first stick sent
        try:

            def finished() -> bool:
                # Over once the vehicle has reported the end, not when extrapolated to it.
                t0 = self._pilot[1] if self._pilot is not None else None
                if t0 is None:
                    return False
                now = t.time_boot_ms / 1000.0
                self._report("manoeuvre", m.name, now - t0, length)
                return now >= t0 + length

            await self._watch(finished, length, m.name)
            start_us = self._pilot_start_us
            # The window ends with the signal, before the hover mode takes over again: its
            # levelling (PX4's POSCTL turned the heading back at 80°/s after a yaw step) is
            # no part of the manoeuvre. Not before the signal's length: a report stamped
            # more than a second late (PX4's, starved of a core) sets the reported time
            # back ("restarted", VehicleClock), and a window ended there began after it ended.
            end_us = max(t.time_boot_ms * 1000, start_us + round(length * 1e6))
        finally:
            self._pilot = None
            self._pilot_with = ()
            self.vehicle.manual.sticks.set(roll=0, pitch=0, yaw=0)
            if manual:
                if t.mode_name != hover_mode and t.armed:
                    # Back to the hover, which levels the vehicle the step left tilted.
                    with contextlib.suppress(HexaError):
                        await v.action.set_mode(hover_mode)
                self._end_manual_throttle()
        self._note_stick_gap(m)
        return Window(m, start_us, end_us)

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
