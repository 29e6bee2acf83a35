"""Campaigns: pick a mission, fly it with progress and abort, identify, tune, upload.

The flight uses the campaign runner on the connected vehicle
(:func:`hexagcs.tui.campaignrun.fly_on_connected_vehicle`); identification and tuning
(:func:`hexagcs.tune.pipeline.tune_campaign`, the pipeline autotune uses) run in a thread
after a completed flight,
or on a campaign directory opened with Ctrl+O. Each rate design carries the angle P
designed on it (:func:`hexagcs.tune.angle_stage.with_angle_loops`), as autotune uploads
them. Gains go to the vehicle only after a confirmation, each verified by its echo.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import DataTable, Footer, OptionList, ProgressBar, Static
from textual.widgets.option_list import Option
from textual.worker import Worker

from hexagcs.campaigns.manifest import recorded_excitation
from hexagcs.errors import HexaError
from hexagcs.tui.campaignrun import fly_on_connected_vehicle
from hexagcs.tui.screens.base import HexaScreen
from hexagcs.tui.screens.dialogs import ConfirmScreen, PromptScreen
from hexagcs.tui.tuning import DEFAULT_M, DEFAULT_POLE, parse_design
from hexagcs.tui.widgets.linkstatus import LinkStatus
from hexagcs.tui.widgets.resultplot import ResultPlot
from hexagcs.tune.angle_stage import with_angle_loops
from hexagcs.tune.pipeline import (
    PM_WANTED,
    AxisTune,
    all_gains,
    campaign_profile,
    retune,
    tune_campaign,
)

CAMPAIGNS_DIR = Path("campaigns")


def find_missions(directory: Path) -> list[tuple[Path, Any, str]]:
    """``(path, mission or None, error)`` for every ``*.toml`` in ``directory``."""
    from hexagcs.campaigns.mission import load_mission

    out = []
    for path in sorted(directory.glob("*.toml")):
        try:
            out.append((path, load_mission(path), ""))
        except HexaError as exc:
            out.append((path, None, str(exc)))
    return out


def describe_mission(mission: Any) -> str:
    """A few lines about a mission for the details pane."""
    lines = [
        f"{mission.name}: {mission.description}",
        f"path {mission.path}, {mission.flight_s:.0f} s of flight, "
        f"altitude {mission.altitude_m:g} m, data at {mission.rate_hz:g} Hz",
    ]
    for m in mission.manoeuvres:
        lines.append(f"· {m.name}: {m.axis} {m.input} {m.signal} ({m.use})")
    return "\n".join(lines)


def format_pole(pole: complex | None) -> str:
    """λ as the tune command writes it (``-2+4j``), or ``auto``."""
    if pole is None:
        return "auto"
    return f"{pole.real:.3g}{pole.imag:+.3g}j"


class CampaignScreen(HexaScreen):
    """Missions, their flight, and what the data says."""

    RESULT_LINE = "camp-phase"
    BINDINGS = [
        Binding("ctrl+x", "abort", "Abort"),
        Binding("ctrl+t", "analyse", "Tune"),
        Binding("p", "design", "Pole", show=False),
        Binding("v", "toggle_plot", "Plot", show=False),
        Binding("ctrl+u", "upload", "Upload"),
        Binding("ctrl+g", "to_tuning", "To F6", show=False),
        Binding("ctrl+o", "open", "Open dir", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.missions: list[tuple[Path, Any, str]] = []
        self.results: list[AxisTune] = []
        self.campaign_dir: Path | None = None
        # (profile, parameters) it flew with, and the lowest frequency it excited per axis
        self._vehicle_of_campaign: tuple | None = None
        self.last_result: Any = None  # CampaignResult of the last flight
        self.pole = DEFAULT_POLE
        self.m = DEFAULT_M
        self.uploaded: Any = None  # UploadReport of the last upload
        self.flying_mission: Any = None
        self._flight: Worker | None = None
        self._analysis: Worker | None = None

    def compose(self) -> ComposeResult:
        yield LinkStatus(id="status")
        with Horizontal(id="camp-top"):
            yield OptionList(id="camp-missions")
            yield Static("", id="camp-details")
        yield ProgressBar(id="camp-progress", total=100, show_eta=False)
        yield Static("pick a mission, Enter flies it", id="camp-phase")
        yield DataTable(id="camp-results", cursor_type="row")
        yield ResultPlot(id="camp-plot")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        super().on_mount()
        table = self.query_one(DataTable)
        for key, label, width in (
            ("axis", "Axis", 5),
            ("model", "Model", 14),
            ("fit", "Fit%", 4),
            ("pole", "λ", 11),
            ("kp", "KP", 7),
            ("ki", "KI", 7),
            ("kd", "KD", 7),
            ("note", "Checks", None),
        ):
            table.add_column(label, key=key, width=width)
        self.load_missions()

    # -- missions ------------------------------------------------------------------

    def load_missions(self) -> None:
        """List the missions of the app's missions directory."""
        self.missions = find_missions(self.hexa.missions_dir)
        options = self.query_one(OptionList)
        options.clear_options()
        for path, mission, _error in self.missions:
            label = path.stem if mission is not None else f"{path.stem} (invalid)"
            options.add_option(Option(label, id=str(path)))
        if not self.missions:
            self.show_result(f"no missions in {self.hexa.missions_dir}/", "yellow")
        else:
            options.highlighted = 0

    def _mission_at(self, index: int | None) -> tuple[Path, Any, str] | None:
        if index is None or not 0 <= index < len(self.missions):
            return None
        return self.missions[index]

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        entry = self._mission_at(event.option_index)
        if entry is None:
            return
        path, mission, error = entry
        details = self.query_one("#camp-details", Static)
        if mission is None:
            details.update(Text(error, style="red"))
        else:
            details.update(describe_mission(mission))

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        entry = self._mission_at(event.option_index)
        if entry is None:
            return
        path, mission, error = entry
        if mission is None:
            self.show_result(f"✗ {path.name}: {error}", "red")
            return
        if self.flying:
            self.show_result("a campaign is already flying (Ctrl+X aborts it)", "yellow")
            return
        if self.vehicle_or_say() is None:
            return

        def done(yes: bool | None) -> None:
            if yes:
                self.fly(mission)

        self.app.push_screen(
            ConfirmScreen(
                f"Fly mission {mission.name} now? The vehicle takes off and flies "
                f"{mission.flight_s:.0f} s on its own; Ctrl+X here or Space on the "
                "flight screen lands it.",
                "Fly",
            ),
            done,
        )

    # -- flight --------------------------------------------------------------------

    @property
    def flying(self) -> bool:
        return self._flight is not None and self._flight.is_running

    def fly(self, mission: Any) -> None:
        """Fly ``mission`` on the connected vehicle (a worker; Ctrl+X aborts)."""
        out = CAMPAIGNS_DIR / f"{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        self.flying_mission = mission
        # The tuning screen's autotune proposes the mission picked here.
        self.hexa.picked_mission = mission.source
        self._flight = self._run_flight(mission, out)
        self.hexa.campaign_worker = self._flight

    @work(group="campaign", exclusive=True)
    async def _run_flight(self, mission: Any, out: Path) -> None:
        bar = self.query_one(ProgressBar)
        bar.update(total=max(mission.flight_s, 1.0), progress=0)
        self.show_result(f"{mission.name}: starting…")
        self.hexa.note(f"campaign {mission.name} → {out}")
        try:
            result = await fly_on_connected_vehicle(self.hexa, mission, out, self._on_progress)
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            self.hexa.note(str(exc), 3)
            self.campaign_dir = out if (out / "manifest.json").exists() else None
            return
        self.last_result = result
        self.campaign_dir = result.out_dir
        status = result.status
        text = f"{mission.name}: {status} ({result.sim_s:.0f} s flown) in {result.out_dir}"
        self.hexa.note(text, 6 if status == "complete" else 4)
        if status == "complete":
            bar.update(progress=bar.total)
            self.show_result(f"✓ {text}; identifying and tuning…", "green")
            self.analyse(result.out_dir)
        else:
            self.show_result(f"{text}: {result.manifest.get('reason', '')}", "yellow")

    def _on_progress(self, p: Any) -> None:
        if p.phase == "manoeuvre":
            text = (
                f"{p.manoeuvre}: {p.done_s:5.1f}/{p.total_s:.0f} s | {p.mode} "
                f"alt {p.altitude:4.1f} m roll {p.roll_deg:+5.1f}° pitch {p.pitch_deg:+5.1f}°"
            )
        else:
            text = (
                f"{p.phase} | {p.mode} {'armed' if p.armed else 'disarmed'} alt {p.altitude:4.1f} m"
            )
        self.show_result(text)
        mission = self.flying_mission
        if p.phase == "manoeuvre" and mission is not None:
            # Progress through the mission's flight: where this manoeuvre starts in the
            # schedule, plus its own share.
            start = next((s for m, s in mission.schedule() if m.name == p.manoeuvre), 0.0)
            self.query_one(ProgressBar).update(progress=start + min(p.done_s, p.total_s))

    def action_abort(self) -> None:
        if self.flying:
            self.abort()
        else:
            self.show_result("no campaign flying")

    def abort(self) -> None:
        """Stop the campaign: the runner levels the vehicle and lands it."""
        if self._flight is not None:
            self._flight.cancel()
            self.show_result("aborting: levelling and landing…", "bold yellow")
            self.hexa.note("campaign aborted by the pilot", 4)

    # -- analysis ------------------------------------------------------------------

    def action_analyse(self) -> None:
        if self.campaign_dir is None:
            self.show_result("no campaign yet: fly one, or Ctrl+O opens a directory", "yellow")
            return
        self.analyse(self.campaign_dir)

    def action_open(self) -> None:
        def done(path: str | None) -> None:
            if path:
                self.campaign_dir = Path(path.strip())
                self.analyse(self.campaign_dir)

        self.app.push_screen(
            PromptScreen("Open a campaign directory", str(self.campaign_dir or CAMPAIGNS_DIR)),
            done,
        )

    def analyse(self, directory: Path) -> None:
        """Identify and tune the campaign in ``directory`` (in a thread)."""
        self._analysis = self._run_analysis(Path(directory))

    @work(group="analysis", exclusive=True)
    async def _run_analysis(self, directory: Path) -> None:
        self.show_result(f"identifying and tuning {directory}…")
        try:
            results = await asyncio.to_thread(self._tune, directory)
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            return
        self.results = results
        self.show_results()
        ok = [r for r in results if r.gains]
        self.show_result(
            f"{len(ok)} of {len(results)} axes tuned for λ = {format_pole(self.pole)}, "
            f"m = {self.m:g}; v plot, p pole, Ctrl+U upload",
            "green" if ok else "yellow",
        )

    def _tune(self, directory: Path) -> list[AxisTune]:
        # The angle P designed on each rate design goes with it, as autotune uploads them:
        # new rate gains under the old angle P are a loop nothing has checked.
        self._vehicle_of_campaign = (
            *campaign_profile(directory),
            recorded_excitation(directory),
        )
        return with_angle_loops(
            tune_campaign(directory, self.pole, self.m), *self._vehicle_of_campaign
        )

    def _retune(self) -> list[AxisTune]:
        again = retune(self.results, None, self.pole, self.m)
        if self._vehicle_of_campaign is None:
            return again
        return with_angle_loops(again, *self._vehicle_of_campaign)

    def show_results(self) -> None:
        """Fill the results table and plot the selected axis."""
        table = self.query_one(DataTable)
        table.clear()

        def num(x: float | None) -> str:
            return "–" if x is None else f"{x:.3g}"

        for r in self.results:
            note = r.error or ("; ".join(r.warnings) if r.warnings else "ok")
            tuned = bool(r.params)
            style = "red" if r.error or not tuned else ("yellow" if r.warnings else "green")
            table.add_row(
                r.axis,
                r.model or "–",
                "–" if r.fit is None else f"{r.fit:.0f}",
                format_pole(r.pole) if tuned else "–",
                num(r.kp if tuned else None),
                num(r.ki if tuned else None),
                num(r.kd if tuned else None),
                Text(note, style=style),
                key=r.axis,
            )
        self._plot_selected()

    def _plot_selected(self) -> None:
        table = self.query_one(DataTable)
        row = table.cursor_row
        result = self.results[row] if 0 <= row < len(self.results) else None
        self.query_one(ResultPlot).show(result)

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        self._plot_selected()

    def action_toggle_plot(self) -> None:
        plot = self.query_one(ResultPlot)
        plot.show(plot.result, "step" if plot.kind == "validation" else "validation")

    def action_design(self) -> None:
        def done(text: str | None) -> None:
            if text is None:
                return
            try:
                self.pole, self.m = parse_design(text)
            except HexaError as exc:
                self.show_result(f"✗ {exc}", "red")
                return
            if self.results:
                self.results = self._retune()
                self.show_results()
            self.show_result(f"design: λ = {format_pole(self.pole)}, m = {self.m:g}")

        self.app.push_screen(
            PromptScreen(
                "Dominant pole λ and factor m",
                f"{format_pole(self.pole)} {self.m:g}",
                f"auto: the fastest pair keeping {PM_WANTED:g}° phase margin as flown "
                "(autotune's rule); other poles go left of −m·α (thesis: -2+4j 3)",
            ),
            done,
        )

    # -- upload --------------------------------------------------------------------

    def action_to_tuning(self) -> None:
        """Hand the designs over to the tuning screen: their gains shown there as the
        values to upload, each design's step drawn beside the steps flown there."""
        tuned = [r for r in self.results if r.params]
        if not tuned:
            self.show_result("nothing to hand over: no axis tuned yet (Ctrl+T)", "yellow")
            return
        self.hexa.proposed = tuned
        self.app.switch_mode("tuning")

    def action_upload(self) -> None:
        gains = all_gains(self.results)
        if not gains:
            self.show_result("no gains to upload: identify and tune first (Ctrl+T)", "yellow")
            return
        vehicle = self.vehicle_or_say()
        if vehicle is None:
            return
        listing = ", ".join(f"{k} {v:.4g}" for k, v in gains.items())
        warned = [r.axis for r in self.results if r.warnings]
        caution = f" Checks warned on {', '.join(warned)}." if warned else ""

        def done(yes: bool | None) -> None:
            if yes:
                self._upload(vehicle, gains)

        self.app.push_screen(
            ConfirmScreen(f"Upload these gains to the vehicle?{caution}\n{listing}", "Upload"),
            done,
        )

    @work(group="campaign-upload", exclusive=True)
    async def _upload(self, vehicle: Any, gains: dict[str, float]) -> None:
        self.show_result(f"uploading {len(gains)} parameters…")
        try:
            report = await vehicle.param.upload(gains)
        except HexaError as exc:
            self.show_result(f"✗ upload: {exc}", "bold red")
            return
        self.uploaded = report
        text = f"upload: {report.summary()}"
        self.show_result(("✓ " if report.ok else "✗ ") + text, "green" if report.ok else "red")
        self.hexa.note(text, 6 if report.ok else 4)
