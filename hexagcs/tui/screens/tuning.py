"""Tuning: the connected vehicle's rate and angle loop gains, per axis, by hand.

The gains are the ones the vehicle's profile names (``rate_gain_names`` and
``angle_gain_names``), read from the vehicle when the screen is first shown: those are
the values revert goes back to. Values are nudged by a step (a share of the opened value)
or typed; roll and pitch may be locked together. An upload sets what changed through the
verified parameter API and then reads every uploaded gain back from the vehicle, so the
table's last column is what the vehicle has, not what was sent.

``t`` flies a rate step on the axis shown (:func:`hexagcs.tui.steptest.fly_step`: the
verification's step, from a hover, within the campaign runner's abort bounds), fetches
only the end of the onboard log and draws the response at the loop rate beside its
set-point, with its rise time, overshoot and settling; ``b`` flies the rate doublet. The
last few tests of each axis stay listed when the axis changes. Designs the campaign
screen hands over (:meth:`TuningScreen.propose`) load their gains as the values shown
and draw, beside each flown step, the design's response and the identified model's with
the gains shown (:func:`hexagcs.tui.steptest.model_step`).

``A`` runs the whole ``hexagcs autotune`` (campaign, identification, design, upload,
verification) on the connected vehicle over the UI's connection
(:mod:`hexagcs.tui.autotunerun`), showing its stage and flight as it goes; the gains it
leaves on the vehicle (read back) are the values shown afterwards. Escape stops it safely.
"""

from __future__ import annotations

import asyncio
import math
import tempfile
import time
from pathlib import Path
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import Footer, Static

from hexagcs import paramfile
from hexagcs.errors import HexaError
from hexagcs.params import same_value
from hexagcs.tui.gaintable import AXES, CSV_HEADER, GainTable, gain_names
from hexagcs.tui.screens.base import HexaScreen
from hexagcs.tui.screens.dialogs import PromptScreen
from hexagcs.tui.widgets.gains import AxisBar, GainsView, format_gain
from hexagcs.tui.widgets.linkstatus import LinkStatus
from hexagcs.tui.widgets.resultplot import ResultPlot

DEFAULT_FILE = "gains.param"
HINT = "←→ axis ↑↓ gain +/− s step l lock ⏎ type t step b doublet v verify A autotune"
#: Where an autotune writes its run (as ``hexagcs autotune`` does), in the working directory.
RUNS_DIR = Path("runs")
#: Step tests listed per axis.
TESTS_KEPT = 3


class TuningScreen(HexaScreen):
    """Rate and angle loop gains of the connected vehicle."""

    CSS_PATH = "tuning.tcss"
    RESULT_LINE = "tune-result"
    BINDINGS = [
        Binding("left", "axis(-1)", "Axis", show=False),
        Binding("right", "axis(1)", "Axis", show=False),
        Binding("up", "select(-1)", "Gain", show=False),
        Binding("down", "select(1)", "Gain", show=False),
        Binding("plus,equals_sign", "nudge(1)", "+", show=False),
        Binding("minus", "nudge(-1)", "−", show=False),
        Binding("s", "step", "Step", show=False),
        Binding("l", "lock", "Lock", show=False),
        Binding("t", "step_test('step')", "Step", show=False),
        Binding("b", "step_test('doublet')", "Doublet", show=False),
        Binding("v", "verify", "Verify", show=False),
        Binding("A", "autotune", "Autotune"),
        Binding("escape,ctrl+x", "stop_autotune", "Stop", show=False),
        Binding("enter", "type_value", "Type", show=False),
        Binding("ctrl+u", "upload", "Upload"),
        Binding("ctrl+r", "revert", "Revert"),
        Binding("ctrl+s", "save", "Save"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.table: GainTable | None = None
        self.limits: dict[str, float] = {}
        self.axis = "roll"
        self.selected = 0
        self.busy = False
        self._loading = False
        self.tests: dict[str, list[Any]] = {a: [] for a in AXES}  # newest last
        self.tests_dir: Path | None = None
        # Designs handed over by the campaign screen (axis → AxisTune), once applied.
        self.designs: dict[str, Any] = {}
        # What verifying a design found (axis → design_vs_flight's record).
        self.verdicts: dict[str, dict[str, Any]] = {}
        # The autotune running or last run from here (hexagcs.tui.autotunerun.AutotuneRun).
        self.autotune: Any = None
        self._autotune_shown: list[str] = []

    def compose(self) -> ComposeResult:
        yield LinkStatus(id="status")
        yield AxisBar(id="tune-axes")
        yield GainsView(id="tune-gains")
        yield ResultPlot(id="tune-plot")
        yield Static("", id="tune-tests")
        yield Static(HINT, id="tune-hint")
        yield Static("", id="tune-result")
        yield Footer(compact=True)

    def refresh_status(self) -> None:
        super().refresh_status()
        run = self.autotune
        if run is not None and run.active and run.lines() != self._autotune_shown:
            self._show_tests()
        if self.table is None and not self._loading and self.hexa.vehicle is not None:
            self._loading = True
            self._open(self.hexa.vehicle)
        if self.table is not None and getattr(self.hexa, "proposed", None):
            self.propose(self.hexa.proposed)
            self.hexa.proposed = None

    def propose(self, results: list[Any]) -> None:
        """Show the gains of a campaign's designs (:class:`hexagcs.tune.design.AxisTune`)
        as the values to upload, and keep each design to draw beside the flown steps."""
        moved = []
        for r in results:
            if not r.params:
                continue
            self.designs[r.axis] = r
            for name, value in r.params.items():
                g = self.table.by_name(name)
                if g is not None and math.isfinite(value) and value >= 0.0:
                    g.value = float(value)
                    moved.append(g)
        if results and results[0].axis in AXES:
            self.axis = results[0].axis
        self.redraw()
        axes = ", ".join(self.designs) or "none"
        self.show_result(
            f"campaign design loaded for {axes}: {len(moved)} gains shown, not uploaded "
            "(Ctrl+U uploads, t flies a step with them)",
            "green" if moved else "yellow",
        )

    # -- opening -------------------------------------------------------------------

    @work(group="tune-io", exclusive=True)
    async def _open(self, vehicle: Any) -> None:
        """Read the profile's gains and rate limits from the vehicle (the opened values)."""
        profile = vehicle.profile
        names = [(a, *n) for a in AXES for n in gain_names(profile, a)]
        if not names:
            self.show_result(f"✗ {profile.unsupported('its gains').args[0]}", "red")
            self._loading = False
            return
        self.show_result(f"reading {len(names)} gains from {profile.label}…")
        limits = [profile.rate_limit_param(a) for a in AXES]
        wanted = list(dict.fromkeys(filter(None, [n[3] for n in names] + limits)))
        # All at once: one round trip instead of one per gain.
        read = await asyncio.gather(*(vehicle.param.get(n) for n in wanted), return_exceptions=True)
        for exc in read:
            if isinstance(exc, BaseException) and not isinstance(exc, HexaError):
                raise exc
        values = {n: v for n, v in zip(wanted, read, strict=True) if isinstance(v, float)}
        missing = []
        for name in (n for n in wanted if n not in values):
            # Once more on its own: many reads at once over a busy link can lose one.
            try:
                values[name] = await vehicle.param.get(name)
            except HexaError:
                missing.append(name)
        self.table = GainTable.from_values(names, values)
        self.limits = {a: profile.rate_limit_dps(a, values) for a in AXES}
        self._loading = False
        self.redraw()
        text = f"{len(self.table.gains)} gains read from {profile.label}"
        if missing:
            text += f"; not on the vehicle: {', '.join(missing)}"
        self.show_result(text, "yellow" if missing else "")

    # -- drawing -------------------------------------------------------------------

    def rows(self):
        return self.table.axis(self.axis) if self.table is not None else []

    def current(self):
        rows = self.rows()
        return rows[self.selected] if rows else None

    def redraw(self) -> None:
        if self.table is None:
            return
        rows = self.rows()
        self.selected = min(self.selected, max(len(rows) - 1, 0))
        self.query_one(AxisBar).show(self.axis, self.table, self.limits)
        self.query_one(GainsView).show(rows, self.selected)
        self._show_tests()

    def _show_tests(self) -> None:
        """The axis's last tests, newest first, and the newest drawn; while an autotune
        runs, its stage and flight instead (and after it, its verdict first)."""
        tests = self.tests.get(self.axis, [])
        lines = [step_line(i, s) for i, s in reversed(list(enumerate(tests, 1)))]
        run = self.autotune
        if run is not None and run.active:
            lines = self._autotune_shown = run.lines()
        elif run is not None and run.summary is not None:
            from hexagcs.tui.autotunerun import verdict_lines

            said = verdict_lines(run.summary).get(self.axis)
            lines = ([f"autotune {said}"] if said else []) + lines
        self.query_one("#tune-tests", Static).update(
            "\n".join(lines[:TESTS_KEPT])
            or f"{self.axis}: no step test yet (t flies a step, b a doublet, A autotunes)"
        )
        plot = self.query_one(ResultPlot)
        design = self.designs.get(self.axis)
        if tests:
            s = tests[-1]
            predicted = self.predictions(s, design)
            plot.show_flown(
                f"{s.axis} rate {s.kind}, deg/s vs s ({s.rate_hz:g} Hz)",
                s.t, s.y, s.ref, predicted,
            )  # fmt: skip
        elif design is not None:
            plot.show(design, "step")  # the design's step, designed and as it will fly
        else:
            plot.show(None)

    def predictions(self, s: Any, design: Any) -> dict[str, Any]:
        """What a handed-over design foretells for the flown test ``s``: the design's own
        closed loop on the same set-point, and (for a step) its identified model flown
        with the gains shown now, so a nudge shows its effect before it flies."""
        if design is None:
            return {}
        from hexagcs.tui.steptest import model_step
        from hexagcs.tune.advice import design_response

        out = {}
        if design.closed_loop:
            # From the rate the vehicle had when the set-point moved.
            out["design"] = design_response(design.closed_loop, s.t, s.ref, s.y[0])
        if s.kind == "step" and self.table is not None and self.hexa.vehicle is not None:
            v = self.hexa.vehicle
            params = {**v.param.values(), **self.table.values()}
            try:
                y = model_step(design, v.profile, params, s.t, s.ref, float(s.y[0]))
            except (HexaError, ValueError) as exc:
                self.hexa.note(f"{s.axis}: no model prediction: {exc}", 4)
                y = None
            if y is not None:
                out["model, gains shown"] = y
        return out

    # -- keys ----------------------------------------------------------------------

    def action_axis(self, direction: int) -> None:
        self.axis = AXES[(AXES.index(self.axis) + direction) % len(AXES)]
        self.redraw()

    def action_select(self, direction: int) -> None:
        n = len(self.rows())
        if n:
            self.selected = (self.selected + direction) % n
            self.redraw()

    def action_nudge(self, direction: int) -> None:
        g = self.current()
        if g is None:
            return
        try:
            changed = self.table.nudge(g, direction)
        except ValueError as exc:
            self.show_result(f"✗ {exc}", "yellow")
            return
        self._say_changed(changed)

    def _say_changed(self, changed) -> None:
        self.redraw()
        self.show_result(
            "  ".join(f"{c.name} {format_gain(c.value)}" for c in changed)
            + "  (not uploaded: Ctrl+U)"
        )

    def action_step(self) -> None:
        if self.table is not None:
            self.table.cycle_step()
            self.redraw()

    def action_lock(self) -> None:
        if self.table is not None:
            self.table.locked = not self.table.locked
            self.redraw()
            state = (
                "locked: a change moves both by the same factor"
                if self.table.locked
                else "unlocked"
            )
            self.show_result(f"roll and pitch {state}")

    def action_type_value(self) -> None:
        g = self.current()
        if g is None:
            return

        def done(text: str | None) -> None:
            if text is None:
                return
            try:
                changed = self.table.set_value(g, float(text.strip()))
            except ValueError as exc:
                why = str(exc) if g.name in str(exc) else f"{text.strip()!r} is not a number"
                self.show_result(f"✗ {why}", "red")
                return
            self._say_changed(changed)

        detail = f"opened at {format_gain(g.opened)}, vehicle has {format_gain(g.vehicle)}"
        self.app.push_screen(PromptScreen(f"Set {g.name}", format_gain(g.value), detail), done)

    # -- vehicle -------------------------------------------------------------------

    def action_upload(self) -> None:
        if self.table is None:
            return
        pending = self.table.pending()
        if not pending:
            self.show_result("nothing to upload: the vehicle has every value shown")
            return
        vehicle = self.vehicle_or_say()
        if vehicle is not None:
            self._upload(vehicle, pending, "upload")

    def action_revert(self) -> None:
        if self.table is None:
            return
        self.table.revert()
        self.redraw()
        pending = self.table.pending()
        vehicle = self.vehicle_or_say() if pending else None
        if vehicle is not None:
            self._upload(vehicle, pending, "revert")
        elif not pending:
            self.show_result("reverted: the vehicle already has the gains the screen opened with")

    @work(group="tune-io", exclusive=True)
    async def _upload(self, vehicle: Any, values: dict[str, float], what: str) -> None:
        self.busy = True
        try:
            await self._upload_now(vehicle, values, what)
        except HexaError as exc:
            self.show_result(f"✗ {what}: {exc}", "bold red")
        finally:
            self.busy = False

    async def _upload_now(self, vehicle: Any, values: dict[str, float], what: str) -> bool:
        """Set ``values`` and read them back; True when every one is on the vehicle."""
        self.show_result(f"{what}: setting {len(values)} gains…")
        report = await vehicle.param.upload(values)
        back: dict[str, float] = {}
        for name in values:
            try:
                back[name] = await vehicle.param.get(name)
            except HexaError as exc:
                self.hexa.note(f"{name}: no read-back: {exc}", 4)
        differ = self.table.read_back(back)
        differ += [  # the values sent that the table does not show
            n
            for n, x in values.items()
            if self.table.by_name(n) is None and n in back and not same_value(back[n], x)
        ]
        self.redraw()
        text = f"{what}: {report.summary()}"
        unread = [n for n in values if n not in back]
        if differ or unread:
            text += "; the vehicle reads " + ", ".join(
                [f"{n} {format_gain(back[n])}" for n in differ] + [f"{n} ?" for n in unread]
            )
        else:
            text += f"; read back: all {len(back)} equal"
        ok = report.ok and not differ and not unread
        self.show_result(("✓ " if ok else "✗ ") + text, "green" if ok else "red")
        self.hexa.note(text, 6 if ok else 4)
        return ok

    # -- step test -----------------------------------------------------------------

    def _flyable(self, what: str) -> Any:
        """The vehicle when a test may fly now (else None, the result line says why)."""
        if self.busy:
            self.show_result("busy: wait for what runs to finish", "yellow")
            return None
        vehicle = self.vehicle_or_say()
        if vehicle is None:
            return None
        from hexagcs.tui.steptest import hovering

        t = vehicle.telemetry
        if t.armed and not hovering(vehicle):
            modes = " or ".join(vehicle.profile.hover_modes)
            self.show_result(
                f"✗ {what}: armed in {t.mode_name} at {t.altitude:.1f} m; it flies from "
                f"a hover in {modes} (keys 2, 3) or from the ground",
                "yellow",
            )
            return None
        return vehicle

    def action_step_test(self, kind: str = "step") -> None:
        if self._flyable(f"{kind} test") is not None:
            self._step_test(self.axis, kind)

    @work(group="tune-io", exclusive=True)
    async def _step_test(self, axis: str, kind: str = "step") -> None:
        self.busy = True
        try:
            step = await self._fly_test(axis, kind)
            self.show_result(
                f"✓ {axis}: {step_line(0, step)[3:]}; log {step.fetched_bytes / 1e3:.0f}/"
                f"{step.log_bytes / 1e3:.0f} kB, {step.fetch_s:.2f} s",
                "green",
            )
        except HexaError as exc:
            self.show_result(f"✗ {axis} {kind} test: {exc}", "bold red")
        finally:
            self.busy = False

    async def _fly_test(self, axis: str, kind: str) -> Any:
        """Fly one test (:func:`hexagcs.tui.steptest.fly_step`), keep it and draw it."""
        from hexagcs.tui.steptest import fly_step, hovering

        what = f"{axis} {kind} test"
        if self.tests_dir is None:
            self.tests_dir = Path(tempfile.mkdtemp(prefix="hexagcs-steps-"))
        out = self.tests_dir / f"{axis}-{sum(len(v) for v in self.tests.values()) + 1}"
        start = "from the hover" if hovering(self.hexa.vehicle) else "taking off"
        self.show_result(f"{what}: {start}…")

        def progress(p) -> None:
            self.show_result(f"{what}: {p.phase} {p.manoeuvre}".rstrip())

        step = await fly_step(self.app, axis, out, progress, kind)
        self.tests[axis] = [*self.tests[axis], step][-TESTS_KEPT:]
        self.redraw()
        return step

    # -- verification of a design ----------------------------------------------------

    def action_verify(self) -> None:
        design = self.designs.get(self.axis)
        if design is None:
            self.show_result(
                f"v verifies a campaign's design: none for {self.axis} here; hand one over "
                "from the campaign screen (F5, Ctrl+G)",
                "yellow",
            )
            return
        vehicle = self._flyable(f"{self.axis} verification")
        if vehicle is not None:
            self._verify(vehicle, self.axis, design)

    @work(group="tune-io", exclusive=True)
    async def _verify(self, vehicle: Any, axis: str, design: Any) -> None:
        """As autotune ends: the design's gains uploaded (and read back), its rate step
        flown and measured, and the flight judged against the design in plain words
        (:func:`hexagcs.tune.advice.design_vs_flight`)."""
        from hexagcs.tune.advice import design_vs_flight

        self.busy = True
        try:
            wanted = {n: x for n, x in design.params.items() if self.table.by_name(n)}
            pending = {n: g.value for n in wanted if (g := self.table.by_name(n)).pending}
            # What the design sets beside the gains shown (hexa-sitl's integrator limit and
            # derivative filter) goes up with them, as autotune uploads it: the step
            # flown is then the one the design predicts.
            held = vehicle.param.values()
            beside = {
                n: x
                for n, x in design.params.items()
                if self.table.by_name(n) is None and not (n in held and same_value(held[n], x))
            }
            upload = {**pending, **beside}
            if upload and not await self._upload_now(vehicle, upload, f"{axis} verify"):
                return
            step = await self._fly_test(axis, "step")
            verdict = design_vs_flight(design.designed, step.metrics)
            self.verdicts[axis] = verdict
            ok = verdict.get("as_designed")
            self.show_result(
                f"{'✓' if ok else '✗'} {axis} verified: {verdict['verdict']}",
                "green" if ok else "yellow",
            )
            self.hexa.note(f"{axis}: {verdict['verdict']}", 6 if ok else 4)
        except HexaError as exc:
            self.show_result(f"✗ {axis} verification: {exc}", "bold red")
        finally:
            self.busy = False

    # -- the whole autotune ----------------------------------------------------------

    def action_autotune(self) -> None:
        """Ask for the mission (proposed: the profile's, or the one the campaign screen
        last flew), then run the whole autotune with it."""
        from hexagcs.tui.autotunerun import default_mission_path, load_autotune_mission

        if self.autotune is not None and self.autotune.active:
            self.show_result("an autotune runs: Escape stops it", "yellow")
            return
        vehicle = self._flyable("autotune")
        if vehicle is None:
            return
        if vehicle.telemetry.armed:
            self.show_result(
                "✗ autotune: its campaign takes off from the ground; land first (key 4)",
                "yellow",
            )
            return
        proposed = default_mission_path(self.hexa, vehicle.profile)

        def done(text: str | None) -> None:
            if text is None:
                return
            try:
                mission = load_autotune_mission(text)
            except HexaError as exc:
                self.show_result(f"✗ autotune: {exc}", "red")
                return
            self.start_autotune(mission)

        detail = (
            "Enter flies it on the connected vehicle: take-off, the campaign, landing, "
            "identification, design, upload, verification flights; Escape on the tuning "
            "screen stops it (the vehicle lands)"
        )
        self.app.push_screen(
            PromptScreen("Autotune with the mission", str(proposed or ""), detail), done
        )

    def start_autotune(self, mission: Any) -> None:
        """Run the autotune of ``mission`` in a worker (the UI stays live)."""
        from hexagcs.tui.autotunerun import AutotuneRun

        out = RUNS_DIR / f"{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        run = self.autotune = AutotuneRun(mission, out)
        run.worker = self._autotune(run)
        self.hexa.campaign_worker = run
        self.hexa.note(f"autotune {mission.name} → {out}")
        self._show_tests()

    def action_stop_autotune(self) -> None:
        run = self.autotune
        if run is None or not run.active:
            self.show_result("no autotune running (A starts one)")
            return
        run.cancel()
        self.hexa.note(f"autotune stopped by the pilot in the {run.stage or 'start'}", 4)
        self._show_tests()

    @work(group="autotune")
    async def _autotune(self, run: Any) -> None:
        from hexagcs.tui.autotunerun import autotune_on_connected_vehicle, verdict_lines

        self.busy = True
        self.show_result(f"autotune {run.mission.name}: starting…")
        try:
            run.summary = await autotune_on_connected_vehicle(self.hexa, run)
        except HexaError as exc:
            run.error = str(exc)
        except asyncio.CancelledError:
            run.error = f"stopped in the {run.stage or 'start'}"
            raise
        finally:
            run.finished = True
            self.busy = False
            self.hexa.campaign_worker = None
            # What the vehicle has now, whatever happened: the autotune's gains, or the
            # gains before it where a verification failed and they were put back.
            await self._read_gains_back()
            self._say_autotune(run, verdict_lines)

    async def _read_gains_back(self) -> None:
        """Read every gain of the table from the vehicle; those are the values shown."""
        vehicle = self.hexa.vehicle
        if self.table is None or vehicle is None:
            return
        back = {}
        for g in self.table.gains:
            try:
                back[g.name] = await vehicle.param.get(g.name)
            except HexaError as exc:
                self.hexa.note(f"{g.name}: no read-back: {exc}", 4)
        for name, value in back.items():
            self.table.by_name(name).value = value
        self.table.read_back(back)
        self.limits = {a: vehicle.profile.rate_limit_dps(a, vehicle.param.values()) for a in AXES}
        self.redraw()

    def _say_autotune(self, run: Any, verdict_lines) -> None:
        if run.summary is None:
            text = f"✗ autotune {run.mission.name}: {run.error}"
            self.show_result(text, "bold red")
            self.hexa.note(text, 3)
            return
        axes = run.summary.get("axes", {})
        good = [a for a, x in axes.items() if (x.get("design_vs_flight") or {}).get("as_designed")]
        tuned = [a for a, x in axes.items() if x.get("params")]
        for ax, line in verdict_lines(run.summary).items():
            self.hexa.note(f"autotune {line}", 6 if ax in good else 4)
        self.hexa.note(f"autotune {run.mission.name}: report {run.out / 'report.md'}")
        text = (
            f"autotune {run.mission.name}: {', '.join(tuned) or 'no axis'} tuned, read back; "
            f"as designed: {', '.join(good) or 'none'}"
        )
        self.show_result(("✓ " if tuned else "✗ ") + text, "green" if tuned else "yellow")

    # -- files ---------------------------------------------------------------------

    def action_save(self) -> None:
        if self.table is None:
            return

        def done(path: str | None) -> None:
            if path:
                self.save(path.strip())

        self.app.push_screen(PromptScreen("Save the gains shown to", DEFAULT_FILE), done)

    def save(self, path: str) -> None:
        """Write the gains shown (all axes) to a ``.param`` file."""
        label = self.hexa.vehicle.profile.label if self.hexa.vehicle is not None else ""
        try:
            paramfile.save(path, self.table.values(), (f"gains shown by hexagcs fly ({label})",))
        except (HexaError, ValueError) as exc:
            self.show_result(f"✗ {exc}", "bold red")
            return
        self.show_result(f"✓ {len(self.table.gains)} gains saved to {path}", "green")

    # -- export --------------------------------------------------------------------

    def export_tables(self) -> dict[str, tuple[tuple[str, ...], list[tuple[str, ...]]]]:
        """What the export key writes as CSV besides the screenshot: the gains shown."""
        if self.table is None:
            return {}
        return {"gains": (CSV_HEADER, self.table.csv_rows())}

    def result_text(self) -> str:
        return str(self.query_one(f"#{self.RESULT_LINE}", Static).render())


def step_line(n: int, step: Any) -> str:
    """``#2 rise 0.081 s  overshoot 4.2 %  settling 0.31 s`` of a step test's metrics
    (settling "none": the rate never stayed within 2 % of its set-point in the step)."""

    def num(key: str, fmt: str, unit: str) -> str:
        x = step.metrics.get(key, math.nan)
        if x == math.inf and key == "settling_s":
            return "none"
        return f"{x:{fmt}} {unit}" if math.isfinite(x) else "–"

    kind = getattr(step, "kind", "step")
    peak = f"  peak ×{num('peak_ratio', '.2f', '')}".rstrip() if kind == "doublet" else ""
    return (
        f"#{n} {kind} rise {num('rise_s', '.3f', 's')}  "
        f"overshoot {num('overshoot_pct', '.1f', '%')}  "
        f"settling {num('settling_s', '.3f', 's')}{peak}"
    )
