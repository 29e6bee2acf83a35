"""Onboard logs: list, download with progress (cancellable), erase.

Downloads go through ``vehicle.logs.download``, which resumes an interrupted transfer
from its ``.part`` file, so cancelling here loses nothing already received.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import DataTable, Footer, ProgressBar, Static
from textual.worker import Worker

from hexagcs.errors import HexaError
from hexagcs.link.transfer import Progress
from hexagcs.tui.screens.base import HexaScreen
from hexagcs.tui.screens.dialogs import ConfirmScreen, PromptScreen
from hexagcs.tui.widgets.linkstatus import LinkStatus

DOWNLOAD_DIR = Path("logs")
#: Progress callbacks come per packet; the bar is updated at most this often (s).
PROGRESS_EVERY_S = 0.1


def human_size(n: int) -> str:
    """Bytes as B, kB or MB."""
    if n < 1000:
        return f"{n} B"
    if n < 1_000_000:
        return f"{n / 1000:.1f} kB"
    return f"{n / 1e6:.2f} MB"


def default_path(log_id: int) -> str:
    """Where a log is saved unless the pilot says otherwise."""
    return str(DOWNLOAD_DIR / f"log_{log_id:03d}.bin")


class LogsScreen(HexaScreen):
    """The vehicle's onboard logs."""

    RESULT_LINE = "log-result"
    BINDINGS = [
        Binding("ctrl+r", "list", "List"),
        Binding("ctrl+e", "erase", "Erase all"),
        Binding("ctrl+x", "cancel", "Cancel dl"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.entries: dict[int, object] = {}
        self.listed = False
        self._listing = False
        self._download: Worker | None = None
        self._last_progress = 0.0
        self.last_result = None  # DownloadResult of the last finished download

    def compose(self) -> ComposeResult:
        yield LinkStatus(id="status")
        yield DataTable(id="log-table", cursor_type="row", zebra_stripes=True)
        yield ProgressBar(id="log-progress", total=100, show_eta=False)
        yield Static("", id="log-result")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        super().on_mount()
        table = self.query_one(DataTable)
        table.add_column("Log", key="id", width=5)
        table.add_column("Size", key="size", width=10)
        table.add_column("Time (UTC)", key="time", width=20)

    def refresh_status(self) -> None:
        super().refresh_status()
        if not self.listed and not self._listing and self.hexa.vehicle is not None:
            self.action_list()

    # -- list ----------------------------------------------------------------------

    def action_list(self) -> None:
        vehicle = self.vehicle_or_say()
        if vehicle is not None:
            self._listing = True
            self._list(vehicle)

    @work(group="log-list", exclusive=True)
    async def _list(self, vehicle: Any) -> None:
        self.show_result("listing logs…")
        try:
            entries = await vehicle.logs.list()
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "red")
            return
        finally:
            self._listing = False
        self.listed = True
        self.entries = {e.id: e for e in entries}
        table = self.query_one(DataTable)
        table.clear()
        for e in entries:
            when = (
                time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(e.time_utc)) if e.time_utc else "–"
            )
            table.add_row(str(e.id), human_size(e.size), when, key=str(e.id))
        self.show_result(
            f"{len(entries)} logs; Enter downloads the selected one"
            if entries
            else "no logs on the vehicle"
        )

    # -- download ------------------------------------------------------------------

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        log_id = int(str(event.row_key.value))

        def done(path: str | None) -> None:
            if path:
                self.download(log_id, path.strip())

        self.app.push_screen(PromptScreen(f"Download log {log_id} to", default_path(log_id)), done)

    def download(self, log_id: int, path: str) -> None:
        """Download ``log_id`` to ``path`` in a worker (one download at a time)."""
        if self._download is not None and self._download.is_running:
            self.show_result("a download is already running (Ctrl+X cancels it)", "yellow")
            return
        vehicle = self.vehicle_or_say()
        if vehicle is not None:
            self._download = self._run_download(vehicle, log_id, path)

    @work(group="log-download", exclusive=True)
    async def _run_download(self, vehicle: Any, log_id: int, path: str) -> None:
        entry = self.entries.get(log_id)
        bar = self.query_one(ProgressBar)
        bar.update(total=getattr(entry, "size", None) or 100, progress=0)
        self.show_result(f"downloading log {log_id}…")
        try:
            result = await vehicle.logs.download(
                log_id, path, progress=self._on_progress, entry=entry
            )
        except HexaError as exc:
            self.show_result(f"✗ log {log_id}: {exc}", "bold red")
            self.hexa.note(f"log {log_id}: {exc}", 4)
            return
        bar.update(total=result.size, progress=result.size)
        self.last_result = result
        text = (
            f"✓ log {log_id}: {human_size(result.size)} in {result.seconds:.1f} s "
            f"({human_size(int(result.rate))}/s, {result.method}) → {result.path}"
        )
        self.show_result(text, "green")
        self.hexa.note(text.removeprefix("✓ "))

    def _on_progress(self, p: Progress) -> None:
        now = time.monotonic()
        if now - self._last_progress < PROGRESS_EVERY_S and p.done < p.total:
            return
        self._last_progress = now
        self.query_one(ProgressBar).update(total=p.total or 1, progress=p.done)
        eta = f", {p.eta:.0f} s left" if p.eta is not None else ""
        self.show_result(
            f"{human_size(p.done)} of {human_size(p.total)} at {human_size(int(p.rate))}/s{eta}"
        )

    def action_cancel(self) -> None:
        if self._download is not None and self._download.is_running:
            self._download.cancel()
            self.show_result("download cancelled; starting it again resumes it", "yellow")
        else:
            self.show_result("no download running")

    # -- erase ---------------------------------------------------------------------

    def action_erase(self) -> None:
        vehicle = self.vehicle_or_say()
        if vehicle is None:
            return

        def done(yes: bool | None) -> None:
            if yes:
                self._erase(vehicle)

        n = len(self.entries)
        self.app.push_screen(
            ConfirmScreen(f"Erase all {n} onboard logs? This cannot be undone.", "Erase"),
            done,
        )

    @work(group="log-list", exclusive=True)
    async def _erase(self, vehicle: Any) -> None:
        self.show_result("erasing logs…")
        try:
            await vehicle.logs.erase()
        except HexaError as exc:
            self.show_result(f"✗ {exc}", "bold red")
            return
        self.show_result("✓ logs erased", "green")
        self.hexa.note("onboard logs erased")
        self.listed = False
