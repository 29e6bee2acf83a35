"""Gain uploads that survive the ground station dying half-way.

Before the first PARAM_SET of a gain upload, the values it replaces are on disk
(``DIR/previous.param``) and so is a record of the upload (``DIR/upload.json``, state
``in progress``), both written atomically; a copy of the record goes to the state
directory (``$HEXAGCS_STATE_DIR``, else ``$XDG_STATE_HOME/hexagcs``, else
``~/.local/state/hexagcs``), where a later run finds it whatever directory it writes to.
When the upload has been confirmed the record says ``done`` and the copy is removed.

A later ground station that meets a vehicle with the same MAVLink ids while a copy is left
reads the recorded gains from it: all at their new values, the upload finished after all;
all at the previous ones, nothing landed (or they were put back); each at its new or its
previous value, some of both, the vehicle flies gains no design chose, and
:func:`partial_upload` says in one line how to put the previous ones back
(``hexagcs params load DIR/previous.param``). Values that are neither leave the record
alone (another vehicle, or one changed since).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hexagcs import jsontext, paramfile
from sitl.fileio import atomic_write_text

STATE_ENV = "HEXAGCS_STATE_DIR"
RECORD = "upload.json"
PREVIOUS = "previous.param"


def state_dir() -> Path:
    """Where the records of unfinished uploads are kept for later runs."""
    if os.environ.get(STATE_ENV):
        return Path(os.environ[STATE_ENV])
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "hexagcs"


def vehicle_key(system: int, component: int) -> str:
    """The vehicle a record belongs to: its MAVLink ids. Not its address: the same vehicle
    is reached directly, through a relay or a router; the recorded values themselves tell
    whether the vehicle is the one that was uploaded to (:func:`classify`)."""
    return f"{system}/{component}"


def _copy_path(out: Path) -> Path:
    digest = hashlib.sha256(str(out.resolve()).encode()).hexdigest()[:16]
    return state_dir() / "uploads" / f"{digest}.json"


def begin(
    out: Path, key: str, previous: Mapping[str, float], new: Mapping[str, float], why: str
) -> None:
    """Put the previous values and the record of the upload on disk; call before the
    first PARAM_SET. ``why`` is the comment of ``previous.param``."""
    out.mkdir(parents=True, exist_ok=True)
    paramfile.save(out / PREVIOUS, dict(previous), comments=(why,))
    record = {
        "state": "in progress",
        "vehicle": key,
        "dir": str(out.resolve()),
        "previous": dict(previous),
        "new": dict(new),
    }
    text = jsontext.dumps(record, indent=1) + "\n"
    copy = _copy_path(out)
    copy.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(copy, text)
    atomic_write_text(out / RECORD, text)


def finish(out: Path, state: str = "done") -> None:
    """The upload was confirmed (or undone, ``state="restored"``): the record says so and
    the copy is removed."""
    _copy_path(out).unlink(missing_ok=True)
    path = out / RECORD
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        record["state"] = state
        atomic_write_text(path, jsontext.dumps(record, indent=1) + "\n")
    except (OSError, ValueError):
        pass  # the directory went away: the copy, which later runs read, is gone too


def pending(key: str) -> list[dict[str, Any]]:
    """Records of unfinished uploads to the vehicle ``key``, oldest first."""
    folder = state_dir() / "uploads"
    out = []
    for path in sorted(folder.glob("*.json"), key=lambda p: p.stat().st_mtime):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if record.get("vehicle") == key and record.get("state") == "in progress":
            record["_copy"] = str(path)
            out.append(record)
    return out


def _same(a: float, b: float) -> bool:
    # The vehicle keeps float32: compare to its precision.
    return math.isclose(a, b, rel_tol=1e-5, abs_tol=1e-6)


def classify(record: Mapping[str, Any], onboard: Mapping[str, float]) -> str:
    """What the vehicle's values ``onboard`` say of the upload ``record``: ``"done"`` (all
    new), ``"none"`` (all previous: nothing landed, or it was undone), ``"partial"`` (each
    gain at its new or its previous value, some new and some not) or ``"other"`` (values
    that are neither: changed since, or another vehicle with the same ids)."""
    new, prev = record["new"], record["previous"]
    names = [n for n in new if n in onboard]
    is_new = [_same(onboard[n], float(new[n])) for n in names]
    is_prev = [n in prev and _same(onboard[n], float(prev[n])) for n in names]
    if all(is_new):
        return "done"
    if all(is_prev):
        return "none"
    if any(is_new) and all(a or b for a, b in zip(is_new, is_prev, strict=True)):
        return "partial"
    return "other"


def restore_command(record: Mapping[str, Any], address: str) -> str:
    return f"hexagcs --connect {address} params load {Path(record['dir']) / PREVIOUS}"


async def partial_upload(v, address: str) -> str | None:
    """One line saying how to restore a gain upload to ``v`` that a ground station left
    half-done, or None. Records the vehicle shows finished or untouched are cleared."""
    key = vehicle_key(v.target_system, v.target_component)
    for record in pending(key):
        onboard = {}
        for name in record.get("new", {}):
            onboard[name] = await v.param.get(name)
        verdict = classify(record, onboard)
        if verdict == "other":
            continue
        if verdict == "partial":
            mixed = sum(not _same(onboard[n], float(x)) for n, x in record["new"].items())
            return (
                f"the vehicle at {address} flies a gain upload left half-done "
                f"({len(record['new']) - mixed} of {len(record['new'])} gains of {record['dir']} "
                f"went up); put the previous gains back: {restore_command(record, address)}"
            )
        Path(record["_copy"]).unlink(missing_ok=True)
        finish(Path(record["dir"]), "done" if verdict == "done" else "restored")
    return None


async def refuse_partial_upload(address: str) -> None:
    """:class:`PartialUploadError` when the vehicle at ``address`` flies a gain upload a
    ground station left half-done (one short connection)."""
    from hexagcs.errors import PartialUploadError
    from hexagcs.vehicle import connect

    v = await connect(address, timeout=15.0)
    try:
        why = await partial_upload(v, address)
    finally:
        await v.close()
    if why:
        raise PartialUploadError(why)
