"""A campaign directory's ``manifest.json``: created for a new campaign, read back to resume
one, rewritten atomically after every step."""

from __future__ import annotations

import json
import platform
from pathlib import Path

from hexagcs import __version__, jsontext
from hexagcs.campaigns.mission import Mission, MissionError, parse_mission
from hexagcs.errors import FileFormatError
from sitl.fileio import atomic_write_text

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1


def software() -> dict[str, str]:
    import numpy
    import pymavlink
    import scipy

    return {
        "hexagcs": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "pymavlink": getattr(pymavlink, "__version__", "?"),
    }


class Manifest:
    """The campaign directory's record, saved atomically after every change."""

    def __init__(self, out_dir: Path, mission: Mission, resume: bool) -> None:
        self.path = out_dir / MANIFEST
        if self.path.exists():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise FileFormatError(f"{self.path}: unreadable manifest ({exc})") from None
            if not resume:
                raise FileFormatError(
                    f"{out_dir} already holds a campaign ({old.get('status', '?')}); "
                    "use --resume to continue it or choose another --out"
                )
            if old.get("mission", {}).get("name") != mission.name:
                raise FileFormatError(
                    f"{out_dir} holds mission {old['mission'].get('name')!r}, not {mission.name!r}"
                )
            self.data = old
        else:
            if resume:
                raise FileFormatError(f"{out_dir}: nothing to resume (no {MANIFEST})")
            self.data = {
                "format": MANIFEST_FORMAT,
                "status": "new",
                "mission": {
                    "name": mission.name,
                    "file": str(mission.source),
                    "text": mission.text,
                },
                "software": software(),
                "seed": mission.seed,
                "flights": [],
                "done": [],
                "datasets": [],
                "timings": {},
                "restore": {},
            }
        out_dir.mkdir(parents=True, exist_ok=True)

    def save(self) -> None:
        atomic_write_text(self.path, jsontext.dumps(self.data, indent=1) + "\n")

    @property
    def done(self) -> list[str]:
        return self.data["done"]


def recorded_excitation(campaign_dir: str | Path) -> dict[str, float]:
    """Per axis the lowest frequency (Hz) the mission a campaign directory's manifest
    recorded excites (:meth:`hexagcs.campaigns.mission.Mission.lowest_excited`), for
    designs made after the flight; empty where there is no manifest, it recorded no
    mission text, or the text no longer parses."""
    path = Path(campaign_dir) / MANIFEST
    try:
        recorded = json.loads(path.read_text(encoding="utf-8"))["mission"]
        mission = parse_mission(recorded["text"], Path(recorded.get("file") or "mission.toml"))
    except (OSError, ValueError, KeyError, TypeError, MissionError):
        return {}
    return mission.lowest_excited()
