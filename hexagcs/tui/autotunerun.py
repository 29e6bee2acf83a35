"""``hexagcs autotune`` run from the tuning screen over the UI's own connection.

:func:`autotune_on_connected_vehicle` runs :func:`hexagcs.tune.autotune.autotune` (the
identification campaign, identification, the design and its robust check, the upload,
the verification flights) with ``vehicle`` set to the UI's connection: every flight, read
and upload goes where the UI's link goes, ``udpin:`` included, and the UI's heartbeat
holds the vehicle meanwhile. The keys give the runner the sticks for the whole loop.

:class:`AutotuneRun` follows it for the screen: the stage (:data:`STAGES`), what it does
now, and a stop that is safe in every stage. In a flight (the campaign, the verification)
the worker is cancelled: the campaign runner levels the vehicle and lands it, as a
campaign's abort, and a verification cancelled puts the gains from before the upload
back. On the ground (identification, design, upload) the stop takes effect where the next
stage would begin, so that neither a half-done upload nor a process pool cut off in the
middle is left behind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hexagcs.errors import HexaError, UsageError

if TYPE_CHECKING:
    from hexagcs.campaigns.mission import Mission
    from hexagcs.campaigns.runner import Progress
    from hexagcs.tui.app import HexaApp

#: The loop's stages in order, as :func:`hexagcs.tune.autotune.autotune` announces them.
STAGES = ("campaign", "identification", "design", "upload", "verification")
#: Stages in which the vehicle flies: a stop cancels the flight (the runner lands it).
FLYING = ("campaign", "verification")


class AutotuneStopped(HexaError):
    """The user stopped the autotune between two of its stages."""


def default_mission_path(app: HexaApp, profile: Any) -> Path | None:
    """The mission the autotune proposes: the one last flown on the campaign screen,
    else the profile's ``default_mission`` in the app's missions directory (None when
    the profile names none)."""
    picked = getattr(app, "picked_mission", None)
    if picked is not None:
        return Path(picked)
    name = getattr(profile, "default_mission", "")
    return app.missions_dir / name if name else None


def load_autotune_mission(text: str) -> Mission:
    """The mission at the path ``text`` (validated as ``hexagcs campaign check`` does).

    Raises
    ------
    UsageError
        For an empty path or a missing file; the mission's own errors as
        :func:`hexagcs.campaigns.mission.load_mission` raises them.
    """
    from hexagcs.campaigns.mission import load_mission

    path = Path(text.strip())
    if not text.strip():
        raise UsageError("no mission: type the path of a mission file (missions/*.toml)")
    if not path.is_file():
        raise UsageError(f"{path}: no such mission file")
    return load_mission(path)


@dataclass
class AutotuneRun:
    """An autotune running from the tuning screen: its worker, stage and stop.

    It stands in for a campaign's worker (``HexaApp.campaign_worker``): the flight
    screen's keys leave the sticks alone while it runs, Space stops it, and quitting
    lands the vehicle first.
    """

    mission: Any
    out: Path
    worker: Any = None
    stage: str = ""
    detail: str = ""
    flight: str = ""
    stop_asked: bool = False
    finished: bool = False  # the loop is over (the worker may still read the gains back)
    summary: dict[str, Any] | None = None
    error: str = ""
    log: list[str] = field(default_factory=list)  # every stage and detail, in order

    @property
    def is_running(self) -> bool:
        return self.worker is not None and self.worker.is_running

    @property
    def active(self) -> bool:
        """The loop runs: its stages are what the screen shows."""
        return self.is_running and not self.finished

    def on_stage(self, stage: str, detail: str = "") -> None:
        """:func:`~hexagcs.tune.autotune.autotune`'s ``on_stage``: a stop asked for on
        the ground takes effect here, as the next stage would begin."""
        if self.stop_asked and stage != self.stage:
            raise AutotuneStopped(f"stopped by the user before the {stage}")
        if stage != self.stage:
            self.flight = ""
        self.stage, self.detail = stage, detail
        self.log.append(f"{stage}: {detail}" if detail else stage)

    def on_progress(self, p: Progress) -> None:
        """The campaign runner's progress, within the stage that flies."""
        self.flight = flight_line(p)

    def cancel(self) -> None:
        """Stop: in a flight at once (the runner lands the vehicle), else before the next
        stage."""
        self.stop_asked = True
        if self.stage in FLYING and self.worker is not None:
            self.worker.cancel()

    async def wait(self) -> None:
        if self.worker is not None:
            await self.worker.wait()

    def lines(self) -> list[str]:
        """Three lines for the screen: the stage among :data:`STAGES`, what it does, and
        how to stop it (or that a stop is on its way)."""
        n = STAGES.index(self.stage) + 1 if self.stage in STAGES else 0
        head = f"autotune {self.mission.name} [{n}/{len(STAGES)}] {self.stage or 'starting'}"
        if self.detail:
            head += f": {self.detail}"
        if self.stop_asked:
            tail = (
                "stopping: the vehicle lands"
                if self.stage in FLYING
                else "stopping before the next stage (on the ground)"
            )
        else:
            tail = "Escape stops it: the vehicle lands, the gains before it come back"
        return [head, self.flight or " ", tail]


def flight_line(p: Progress) -> str:
    """One line of the runner's progress: the manoeuvre (i/n) and its time, or the phase,
    with the vehicle's mode and altitude."""
    where = f"| {p.mode} {'armed' if p.armed else 'disarmed'} alt {p.altitude:.1f} m"
    if p.phase == "manoeuvre":
        at = f"{p.number}/{p.count} " if p.count else ""
        return f"manoeuvre {at}{p.manoeuvre} {p.done_s:.1f}/{p.total_s:.0f} s {where}"
    return f"{p.phase} {where}"


def verdict_lines(summary: dict[str, Any]) -> dict[str, str]:
    """Axis → one line of what the autotune found: the verdict of its verification in
    plain words (:func:`hexagcs.tune.advice.design_vs_flight`'s), with the step flown; or
    why the axis was not tuned."""
    out = {}
    for ax, a in summary.get("axes", {}).items():
        if not a.get("params"):
            why = "; ".join(a.get("warnings", [])[:1]) or "no design"
            out[ax] = f"{ax}: not tuned ({why})"
            continue
        v = a.get("verified") or {}
        verdict = (a.get("design_vs_flight") or {}).get("verdict", "not verified")
        rise, os_ = v.get("rise_s", math.nan), v.get("overshoot_pct", math.nan)
        out[ax] = f"{ax}: rise {rise:.3f} s overshoot {os_:.1f} %: {verdict}"
    return out


async def autotune_on_connected_vehicle(
    app: HexaApp, run: AutotuneRun, robust_samples: int | None = None
) -> dict[str, Any]:
    """Run the whole autotune of ``run.mission`` into ``run.out`` on the UI's vehicle
    (``vehicle`` of :func:`~hexagcs.tune.autotune.autotune`), reporting to ``run``; its
    summary (also in ``run.out/autotune.json``).

    Raises
    ------
    HexaError
        What the autotune raises (refused, aborted for safety, a failed verification,
        whose gains before the upload are then back on the vehicle), or
        :class:`AutotuneStopped`.
    """
    from hexagcs.tui.campaignrun import sticks_to_runner
    from hexagcs.tune.autotune import autotune

    async with sticks_to_runner(app) as vehicle:
        # Named in messages only (how to restore gains by hand): the flights, reads and
        # uploads go over the UI's connection.
        local = vehicle.sitl.address if vehicle.sitl is not None else "ADDRESS"
        return await autotune(
            run.mission,
            run.out,
            address=app.address or local,
            progress=run.on_progress,
            robust_samples=robust_samples,
            vehicle=vehicle,
            on_stage=run.on_stage,
        )
