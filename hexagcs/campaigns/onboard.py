"""Manoeuvres flown onboard: the autopilot's System ID mode excites, the runner watches.

A mixin of :class:`~hexagcs.campaigns.runner.Runner`: the excitation's parameters are set
(their values before recorded for the restore), the vehicle enters its System ID mode from
a mode it accepts, the runner waits for the excitation's length or the vehicle's word that
it ended, and puts it back in the hover. The window is marked in reported vehicle time.
"""

from __future__ import annotations

import asyncio
import contextlib

from hexagcs.campaigns.amplitude import HOLD_RAISE_SHARES, height_floor
from hexagcs.campaigns.datasets import Window
from hexagcs.campaigns.mission import Manoeuvre
from hexagcs.errors import HexaError, NoVehicleError


class OnboardPath:
    """The onboard path of a campaign (uses the runner's vehicle, manifest and watch)."""

    @staticmethod
    def _sid_groups(profile, m: Manoeuvre) -> list[dict[str, float]]:
        """The System ID parameter groups of ``m`` where it is flown onboard, else none."""
        if not profile.sid_axes or profile.sid_problems(m):
            return []
        return profile.sid_param_groups(m)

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
        floor = height_floor(t.altitude, self.mission.altitude_m)
        raised: list[asyncio.Task] = []

        def finished() -> bool:
            elapsed = t.vehicle_time_s() - start_us * 1e-6
            self._report("manoeuvre", m.name, elapsed, total)
            if t.altitude < floor and t.mode_name == "SYSTEMID":
                # At the top of its rotors' range the attitude takes the thrust the height
                # needs: stopped here (back to the hover below), flown again smaller.
                stopped.append(
                    f"stopped by hexagcs: the vehicle sank to {t.altitude:.1f} m under the "
                    "excitation, its rotors at their limit"
                )
                return True
            step = len(raised)
            if step < len(HOLD_RAISE_SHARES) and (
                self._drift() > HOLD_RAISE_SHARES[step] * self.mission.max_drift_m
            ):
                # Carried towards the drift limit (a sweep's low end in turbulence): the
                # position hold harder at each of these shares of it, rather than an abort.
                raised.append(asyncio.get_running_loop().create_task(self._hold_harder(m)))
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
            try:
                await v.action.set_mode("SYSTEMID")
            except NoVehicleError:
                # Never seen in SYSTEMID: a short excitation may have begun and ended
                # between two heartbeats, which the vehicle's own words then tell.
                said = [x.text for x in t.texts_since(seq0)]
                start = profile.systemid_started_text
                if not (start and any(x.startswith(start) for x in said)):
                    raise
            await self._watch(finished, total + 2.0, m.name)
            end_us = t.time_boot_ms * 1000
        finally:
            for task in raised:
                with contextlib.suppress(HexaError):
                    await task
            if t.mode_name != hover_mode and t.armed:
                # Back to the altitude-holding hover (the mode stays in SYSTEMID when done);
                # after an abort the landing that follows takes over either way.
                with contextlib.suppress(HexaError):
                    await v.action.set_mode(hover_mode)
            self._end_manual_throttle()
        if stopped:
            self._stopped_by_vehicle = stopped[0].strip()
            ours = stopped[0].startswith("stopped by hexagcs")
            flown = (end_us - start_us) * 1e-6
            self.manifest.data.setdefault("events", []).append(
                f"{m.name}: cut short by {'hexagcs' if ours else 'the vehicle'} after about {flown:.0f} s of {total:g} s "
                f"({stopped[0]}); its dataset holds what was flown"
            )
        return Window(m, start_us, end_us)

    async def _hold_harder(self, m: Manoeuvre) -> None:
        """Raise the excitation's position hold in flight (the profile's
        ``excitation_hold_stronger``; the runner's ``_set_hold``)."""
        hold = self.vehicle.profile.excitation_hold_stronger(self.params)
        await self._set_hold(hold, f"{m.name}: {self._drift():.0f} m from the start")
