"""Sets of byte ranges: what part of a file has arrived, and what is missing."""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable, Iterator


class RangeSet:
    """Disjoint half-open ranges ``[start, end)``, merged as they are added.

    Adding in ascending order (the usual case of a download) costs O(1); a range
    that fills a gap costs a binary search.
    """

    def __init__(self, ranges: Iterable[tuple[int, int]] = ()) -> None:
        self._starts: list[int] = []
        self._ends: list[int] = []
        for s, e in ranges:
            self.add(int(s), int(e))

    def add(self, start: int, end: int) -> None:
        """Include ``[start, end)``."""
        if end <= start:
            return
        starts, ends = self._starts, self._ends
        if not ends or start > ends[-1]:
            starts.append(start)
            ends.append(end)
            return
        if start == ends[-1]:
            ends[-1] = end
            return
        # Ranges touching or overlapping [start, end) are merged into one.
        i = bisect_left(ends, start)
        j = bisect_right(starts, end)
        if i < j:
            start = min(start, starts[i])
            end = max(end, ends[j - 1])
        starts[i:j] = [start]
        ends[i:j] = [end]

    def contains(self, start: int, end: int) -> bool:
        """True when all of ``[start, end)`` is in the set."""
        i = bisect_right(self._starts, start) - 1
        return i >= 0 and self._ends[i] >= end

    def missing(self, start: int, end: int) -> Iterator[tuple[int, int]]:
        """The ranges of ``[start, end)`` not in the set, ascending."""
        pos = start
        i = bisect_right(self._ends, start)  # ranges ending at or before start are skipped
        starts, ends = self._starts, self._ends
        while pos < end and i < len(starts):
            s, e = starts[i], ends[i]
            if e <= pos:
                i += 1
                continue
            if s >= end:
                break
            if s > pos:
                yield pos, s
            pos = max(pos, e)
            i += 1
        if pos < end:
            yield pos, end

    def first_missing(self, start: int = 0) -> int:
        """The lowest offset ≥ ``start`` not in the set."""
        i = bisect_right(self._starts, start) - 1
        if i >= 0 and self._ends[i] > start:
            return self._ends[i]
        return start

    @property
    def total(self) -> int:
        """Bytes covered."""
        return sum(e - s for s, e in zip(self._starts, self._ends, strict=True))

    @property
    def end(self) -> int:
        """End of the highest range (0 when empty)."""
        return self._ends[-1] if self._ends else 0

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(zip(self._starts, self._ends, strict=True))

    def __len__(self) -> int:
        return len(self._starts)

    def as_list(self) -> list[list[int]]:
        """``[[start, end], ...]`` for JSON."""
        return [[s, e] for s, e in self]
