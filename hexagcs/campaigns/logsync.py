"""A campaign's logs: which onboard log each flight wrote, downloading it (resuming a
stalled transfer), fetching the logs an interrupted campaign left on the vehicle, and
flying again what has no log.

:class:`LogSync` is one part of :class:`hexagcs.campaigns.runner.Runner`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hexagcs.errors import HexaError, NoVehicleError

DOWNLOAD_ATTEMPTS = 4  # tries of a stalled log download, each resuming the last


class LogSync:
    """The log part of a campaign (see the module docstring)."""

    async def _note_logs_before(self) -> None:
        # The flight's log is the first one after these: found by --resume even when the
        # ground station died before it could note the log's id.
        try:
            entries = await self.vehicle.logs.list()
        except HexaError:
            return
        # -1 when there is none: PX4 numbers its logs from 0 (ArduPilot from 1).
        self.flight["logs_before"] = max((e.id for e in entries), default=-1)

    async def _download(self) -> Path | None:
        """Download this flight's log, if it armed (and so started one)."""
        if "armed_utc" not in self.flight:
            return None
        v = self.vehicle
        if v.profile.log_settle_s > 0:
            # Written on after disarming: download it once it stopped growing. Where the
            # ids follow no order (PX4's) the newest id need not be this flight's log.
            known = None
            if not v.profile.log_ids_chronological:
                known = self._find_log(self.flight, await v.logs.list())
                if known is None:
                    return None
            try:
                entry = await v.logs.settled(
                    None if known is None else known.id, v.profile.log_settle_s
                )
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
        self.flight["log_utc"] = entry.time_utc  # when it was written, where ids say nothing
        self.manifest.save()
        return await self._download_flight_log(self.flight, entries)

    async def _download_flight_log(self, flight: dict[str, Any], entries: list) -> Path:
        entry = next((e for e in entries if e.id == flight["log_id"]), None)
        if entry is None:
            raise HexaError(f"the vehicle no longer has log {flight['log_id']}")
        path = self.out / f"flight{flight['number']}{self.vehicle.profile.log_suffix}"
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
        if not self.vehicle.profile.log_ids_chronological:
            # Numbered in the order of a directory scan (PX4): the log is the first one
            # written since the flight armed, by the time the vehicle gives it.
            since = [e for e in free if e.time_utc >= int(flight["armed_utc"]) - 1]
            return min(since, key=lambda e: e.time_utc, default=None)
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
