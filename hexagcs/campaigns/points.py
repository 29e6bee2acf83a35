"""Operating points flown in one campaign: parameters set in flight between manoeuvres.

A mixin of :class:`~hexagcs.campaigns.runner.Runner`. A manoeuvre that names a point of
the mission's ``[mission.points]`` (``point = "heavy"``) is flown after the point's
parameters are set on the hovering vehicle (hexa-sitl's ``SIM_MASS`` for a payload,
``SIM_BATT_V`` for a battery, …) and the vehicle has settled on them; a manoeuvre of
another point, or of none, first puts back what the previous point changed. Every value
changed is recorded for the restore before it changes, so a campaign lands with the
vehicle's own parameters back as always. Where the runner knows the vehicle's model
(a local hexa-sitl, or ``sim_truth``), each point's exact hover dynamics go into the
manifest beside its parameters (``points``), for ``hexagcs envelope`` to score against.
"""

from __future__ import annotations

import contextlib

from hexagcs.campaigns.mission import Manoeuvre


class OperatingPoints:
    """The operating points of a campaign (uses the runner's vehicle, manifest and watch)."""

    _point: str = ""
    _point_names: frozenset[str] = frozenset()

    async def _enter_point(self, m: Manoeuvre) -> None:
        """Set ``m``'s operating point on the vehicle in flight, then settle on it."""
        if m.point == self._point:
            return
        wanted = self.mission.point_params(m.point)
        # What the previous point changed comes back to the flight's value.
        change = {n: self.params[n] for n in self._point_names if n not in wanted}
        change.update(wanted)
        await self._record_originals(change)
        report = await self.vehicle.param.upload(change)
        if not report.ok:
            raise report.error(f"{m.name}: operating point '{m.point}' not set")
        self._point, self._point_names = m.point, frozenset(wanted)
        self._note_point(m.point, wanted)
        self._report(f"operating point {m.point or 'of the mission'}")
        await self._settle()

    def _note_point(self, point: str, wanted: dict[str, float]) -> None:
        """The point's parameters, and its truth where known, in the manifest."""
        points = self.manifest.data.setdefault("points", {})
        if not point or point in points:
            return
        entry: dict = {"params": dict(wanted)}
        if self.sitl is not None or self.opts.sim_truth:
            from sitl.model.linearize import truth_summary

            with contextlib.suppress(Exception):
                entry["truth"] = truth_summary({**self.params, **wanted})
        points[point] = entry
        self.manifest.save()
