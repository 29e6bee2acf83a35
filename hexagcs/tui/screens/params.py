"""Parameters: a searchable table, verified edits, ``.param`` load and save.

A set is reported only once the vehicle has echoed the new value (``vehicle.param.set``
verifies the PARAM_VALUE echo); a refusal shows the value the vehicle kept and the
reason it gave. Descriptions, units and ranges come from hexa-sitl's parameter registry
when the name is one of its parameters, the way ground stations read autopilot metadata.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import DataTable, Footer, Input, Static

from hexagcs.errors import HexaError
from hexagcs.tui.screens.base import HexaScreen
from hexagcs.tui.screens.dialogs import PromptScreen
from hexagcs.tui.widgets.linkstatus import LinkStatus

DEFAULT_FILE = "vehicle.param"
COLUMNS = (
    ("name", "Name", 16),
    ("value", "Value", 12),
    ("units", "Units", 6),
    ("doc", "Description", None),
)


def load_metadata() -> dict[str, Any]:
    """hexa-sitl's parameter declarations by name (empty when unavailable)."""
    try:
        from sitl.params import registry
    except ImportError:
        return {}
    return {p.name: p for p in registry()}


def format_value(value: float, integer: bool) -> str:
    """A parameter value as the table shows it."""
    if integer and math.isfinite(value) and value == int(value):
        return str(int(value))
    return f"{value:.6g}"


def matches(name: str, doc: str, query: str) -> bool:
    """True when every word of ``query`` is in the name or the description."""
    hay = f"{name} {doc}".lower()
    return all(w in hay for w in query.lower().split())


class ParamsScreen(HexaScreen):
    """The vehicle's parameters."""

    RESULT_LINE = "param-result"
    BINDINGS = [
        Binding("ctrl+r", "fetch", "Fetch"),
        Binding("ctrl+l", "load", "Load"),
        Binding("ctrl+s", "save", "Save"),
        Binding("ctrl+f", "search", "Search", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.meta: dict[str, Any] = {}
        self.fetched = False
        self._fetching = False

    def compose(self) -> ComposeResult:
        yield LinkStatus(id="status")
        yield Input(placeholder="filter: words of the name or description", id="param-search")
        yield DataTable(id="param-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="param-result")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        super().on_mount()
        table = self.query_one(DataTable)
        for key, label, width in COLUMNS:
            table.add_column(label, key=key, width=width)
        self._load_metadata()

    @work(group="param-meta")
    async def _load_metadata(self) -> None:
        # The registry imports the simulator's modules (numba among them): a thread
        # keeps the first visit to this screen from stalling the UI.
        self.meta = await asyncio.to_thread(load_metadata)
        self.rebuild()

    def refresh_status(self) -> None:
        super().refresh_status()
        if not self.fetched and not self._fetching and self.hexa.vehicle is not None:
            self.action_fetch()

    # -- table ---------------------------------------------------------------------

    def _values(self) -> dict[str, Any]:
        vehicle = self.hexa.vehicle
        return dict(vehicle.param.cache) if vehicle is not None else {}

    def rebuild(self) -> None:
        """Fill the table with the parameters matching the filter."""
        table = self.query_one(DataTable)
        query = self.query_one("#param-search", Input).value
        cursor = table.cursor_row
        table.clear()
        rows = []
        for name, info in sorted(self._values().items()):
            meta = self.meta.get(name)
            doc = meta.doc if meta is not None else ""
            if query and not matches(name, doc, query):
                continue
            # Names that hold every word first: "rat rll p" is ATC_RAT_RLL_P before the
            # parameters whose descriptions happen to share the words.
            rows.append((not matches(name, "", query) if query else False, name, info, meta, doc))
        for _, name, info, meta, doc in sorted(rows, key=lambda r: (r[0], r[1])):
            table.add_row(
                name,
                format_value(info.value, info.is_integer),
                meta.units if meta is not None else "",
                doc,
                key=name,
            )
        if table.row_count:
            table.move_cursor(row=min(max(cursor, 0), table.row_count - 1))

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "param-search":
            self.rebuild()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id == "param-search":
            self.query_one(DataTable).focus()

    def action_search(self) -> None:
        self.query_one("#param-search", Input).focus()

    # -- fetch ---------------------------------------------------------------------

    def action_fetch(self) -> None:
        vehicle = self.vehicle_or_say()
        if vehicle is not None:
            self._fetching = True
            self._fetch(vehicle)

    @work(group="param-io", exclusive=True)
    async def _fetch(self, vehicle: Any) -> None:
        self.show_result("fetching parameters…")
        try:
            values = await vehicle.param.fetch_all()
        except HexaError as exc:
            self.show_result(f"✗ fetch failed: {exc}", "red")
            return
        finally:
            self._fetching = False
        self.fetched = True
        self.rebuild()
        self.show_result(f"{len(values)} parameters")

    # -- edit ----------------------------------------------------------------------

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        name = str(event.row_key.value)
        info = self.hexa.vehicle.param.cache.get(name) if self.hexa.vehicle else None
        if info is None:
            return
        meta = self.meta.get(name)
        detail = f"now {format_value(info.value, info.is_integer)}"
        if meta is not None:
            detail = (
                f"{meta.doc}\nrange {meta.min:g} … {meta.max:g} {meta.units}".rstrip()
                + f"; {detail}"
            )

        def done(text: str | None) -> None:
            if text is not None:
                self.edit(name, text)

        self.app.push_screen(
            PromptScreen(f"Set {name}", format_value(info.value, info.is_integer), detail), done
        )

    def edit(self, name: str, text: str) -> None:
        """Set ``name`` to the number in ``text`` on the vehicle (in a worker)."""
        try:
            value = float(text.strip())
        except ValueError:
            self.show_result(f"✗ {name}: {text.strip()!r} is not a number", "red")
            return
        vehicle = self.vehicle_or_say()
        if vehicle is not None:
            self._set(vehicle, name, value)

    @work(group="param-io")
    async def _set(self, vehicle: Any, name: str, value: float) -> None:
        self.show_result(f"setting {name} = {value:g}…")
        try:
            confirmed = await vehicle.param.set(name, value)
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            self.hexa.note(str(exc), 4)
            self.rebuild()
            return
        self.show_result(f"✓ {name} = {confirmed:g}, confirmed by the vehicle", "green")
        self.hexa.note(f"{name} set to {confirmed:g}")
        self.rebuild()

    # -- files ---------------------------------------------------------------------

    def action_load(self) -> None:
        def done(path: str | None) -> None:
            vehicle = self.vehicle_or_say() if path else None
            if vehicle is not None:
                self._load(vehicle, path.strip())

        self.app.push_screen(
            PromptScreen("Load a .param file onto the vehicle", DEFAULT_FILE), done
        )

    @work(group="param-io", exclusive=True)
    async def _load(self, vehicle: Any, path: str) -> None:
        self.show_result(f"loading {path}…")
        try:
            report = await vehicle.param.load(path)
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            return
        summary = f"{path}: {report.summary()}"
        self.show_result(("✓ " if report.ok else "✗ ") + summary, "green" if report.ok else "red")
        self.hexa.note(summary, 6 if report.ok else 4)
        self.rebuild()

    def action_save(self) -> None:
        def done(path: str | None) -> None:
            vehicle = self.vehicle_or_say() if path else None
            if vehicle is not None:
                self._save(vehicle, path.strip())

        self.app.push_screen(PromptScreen("Save the vehicle's parameters to", DEFAULT_FILE), done)

    @work(group="param-io", exclusive=True)
    async def _save(self, vehicle: Any, path: str) -> None:
        self.show_result(f"saving to {path}…")
        try:
            count = await vehicle.param.save(path, ("saved by hexagcs fly",))
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            return
        except OSError as exc:
            self.show_result(f"✗ {path}: {exc.strerror or exc}", "bold red")
            return
        self.show_result(f"✓ {count} parameters saved to {path}", "green")
        self.rebuild()
