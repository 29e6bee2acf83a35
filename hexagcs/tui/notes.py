"""What the ground station itself has to say: results of commands, refusals, progress."""

from __future__ import annotations

import time
from collections import deque
from typing import NamedTuple

KEEP = 200


class Note(NamedTuple):
    """One line from the ground station; severities are MAV_SEVERITY numbers."""

    seq: int
    wall_time: float
    severity: int
    text: str


class Notes:
    """Numbered notes, so that each screen's message log shows every one once."""

    def __init__(self) -> None:
        self._items: deque[Note] = deque(maxlen=KEEP)
        self._seq = 0

    def add(self, text: str, severity: int = 6) -> Note:
        """Record a note; severity 6 (info), 4 (warning), 3 (error)."""
        self._seq += 1
        note = Note(self._seq, time.time(), severity, text)
        self._items.append(note)
        return note

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    @property
    def last(self) -> Note | None:
        return self._items[-1] if self._items else None
