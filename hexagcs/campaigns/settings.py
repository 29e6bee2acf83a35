"""What a campaign changes on the vehicle and puts back: the values it records before
changing them (the manifest's ``restore``, kept across a killed run for ``--resume``), the
reboot for settings taken only at boot, and the restoring after landing. A mixin of
:class:`hexagcs.campaigns.runner.Runner`, like the flight paths.
"""

from __future__ import annotations

import math
from typing import Any

from hexagcs.errors import HexaError, RefusedError


class VehicleSettings:
    """The runner's record of the vehicle's settings (needs ``vehicle``, ``params``,
    ``manifest`` and ``_report`` from the runner)."""

    vehicle: Any
    params: dict[str, float]
    manifest: Any

    async def _reboot(self, names: list[str]) -> None:
        """Reboot the disarmed vehicle for settings that take effect only at boot (ArduCopter's
        batch sampler), and read them back from the new start."""
        v = self.vehicle
        self._report(f"reboot: {', '.join(names)} take effect at boot")
        await v.reboot()
        wrong = [
            n
            for n in names
            if not math.isclose(await v.param.get(n), self.params[n], rel_tol=1e-5, abs_tol=1e-6)
        ]
        if wrong:
            raise RefusedError(
                f"pre-flight: after the reboot the vehicle holds other values of {', '.join(wrong)}"
            )
        self.manifest.data.setdefault("events", []).append(
            f"rebooted for {', '.join(names)} (taken at boot)"
        )
        self.manifest.save()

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

    async def _restore_params(self, in_air: bool = False) -> None:
        """Put the values in the manifest's ``restore`` back, on a vehicle on the ground.

        Each value leaves the record once the vehicle has confirmed it; what could not be
        set stays there for the next try (``--resume``). ``in_air``: on a vehicle that
        stays armed too (a manoeuvre flown from a hover that does not land after it).
        """
        pending = self.manifest.data.get("restore") or {}
        v = self.vehicle
        if not pending or v is None or (v.telemetry.armed and not in_air):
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
