"""JSON text as every parser reads it: non-finite numbers become null.

Python's ``json`` writes ``Infinity`` and ``NaN``, which are not JSON; a step that never
settled (infinite settling time) or a fit that could not be scored would otherwise make
a summary that ``jq`` and browsers refuse. numpy scalars and arrays are written as
numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def plain(obj: Any) -> Any:
    """``obj`` with non-finite floats as None and numpy values as Python ones."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "__dict__") and not isinstance(obj, type):
        return plain(vars(obj))
    return obj


def dumps(obj: Any, **kw: Any) -> str:
    """:func:`json.dumps` of :func:`plain` ``(obj)``, refusing anything else non-finite."""
    return json.dumps(plain(obj), allow_nan=False, default=str, **kw)
