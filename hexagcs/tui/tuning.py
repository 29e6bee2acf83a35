"""The campaign screen's tuning: :mod:`hexagcs.tune.pipeline` on a campaign directory.

Identification, the minimum-fit gate, the choice of model, pole pair and m, and the checks
are the pipeline's, the same as ``hexagcs autotune``; this module only reads the design the
user types. The pipeline is CPU work and blocking; the screen runs it in a thread.
"""

from __future__ import annotations

from hexagcs.errors import UsageError
from hexagcs.tune.dominant_poles import parse_pole
from hexagcs.tune.pipeline import DEFAULT_M

#: None: the fastest pole pair whose flown loop keeps the phase margin autotune wants.
DEFAULT_POLE: complex | None = None

__all__ = ["DEFAULT_M", "DEFAULT_POLE", "parse_design"]


def parse_design(text: str) -> tuple[complex | None, float]:
    """``"-2+4j 3"`` → (λ, m); m may be left out (then :data:`DEFAULT_M`); a pole of
    ``auto`` gives None (autotune's choice).

    Raises
    ------
    UsageError
        For text that is not a pole (and a number).
    """
    parts = text.split()
    if not parts or len(parts) > 2:
        raise UsageError("write the pole (or auto) and optionally m, e.g. -2+4j 3")
    pole = None if parts[0].lower() == "auto" else parse_pole(parts[0])
    try:
        m = float(parts[1]) if len(parts) == 2 else DEFAULT_M
    except ValueError:
        raise UsageError(f"m must be a number, got {parts[1]!r}") from None
    return pole, m
