"""Export the screen: an SVG screenshot, and the screen's data as CSV.

A screen with data worth more than a picture (the tuning screen's gains and step tests)
has ``export_tables()``, returning name → (header, rows); each becomes
``<screen>-<stamp>-<name>.csv`` beside the screenshot ``<screen>-<stamp>.svg``. Files are
written atomically, so a half-written export is never left behind.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from sitl.fileio import atomic_write_text

#: Where exports go unless the app is told otherwise (relative to the working directory).
EXPORT_DIR = Path("exports")


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """CSV text of a header and rows."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return out.getvalue()


def stamp(now: float | None = None) -> str:
    """Local date and time for file names: ``20260314-153012``."""
    return time.strftime("%Y%m%d-%H%M%S", time.localtime(now))


def screen_name(screen: Any) -> str:
    """``TuningScreen`` → ``tuning``."""
    return type(screen).__name__.removesuffix("Screen").lower() or "screen"


def export_screen(app: Any, directory: Path = EXPORT_DIR) -> list[Path]:
    """Save ``app``'s current screen as SVG, and its ``export_tables()`` as CSV files.

    Returns the paths written, the screenshot first. Raises OSError when the directory
    cannot be made or a file cannot be written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    screen = app.screen
    base = f"{screen_name(screen)}-{stamp()}"
    n = 1
    while (directory / f"{base}.svg").exists():  # two exports within a second
        n += 1
        base = f"{screen_name(screen)}-{stamp()}-{n}"
    svg = directory / f"{base}.svg"
    atomic_write_text(svg, app.export_screenshot(title=f"hexagcs {screen_name(screen)}"))
    paths = [svg]
    tables = getattr(screen, "export_tables", None)
    for name, (header, rows) in (tables() if tables is not None else {}).items():
        path = directory / f"{base}-{name}.csv"
        atomic_write_text(path, csv_text(header, rows))
        paths.append(path)
    return paths
