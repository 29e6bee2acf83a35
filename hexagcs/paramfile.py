"""Parameter files in MAVProxy's ``.param`` format.

One ``NAME VALUE`` per line; ``#`` starts a comment (whole line or trailing); commas are
accepted as separators (``NAME,VALUE`` as Mission Planner writes them); values are
decimal numbers with an optional exponent (``12``, ``-0.5``, ``1.5e-3``). As in MAVProxy,
an integer parameter (a bitmask, an enum) may be written in ``0x`` hexadecimal, but only
one the vehicle reports as integer-valued (``integer_names``): a hex value is never a
float's. Python's other spellings (``1_000``, ``nan``, ``inf``) are refused.
:func:`save` writes ``%-16.16s %f`` lines sorted by name, as MAVProxy's ``param save``
does, except that a value ``%f`` would round by more
than one part in 10⁴ (small values such as a derivative filter coefficient of 1e-5) is
written with seven significant digits instead, all a MAVLink float carries.
Saving is atomic: readers see the old file or the new one, never a part.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

from hexagcs.errors import FileFormatError
from sitl.fileio import atomic_write_text
from sitl.params import MAX_NAME_LEN

_NAME = re.compile(r"[A-Za-z0-9_]+\Z")
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")
_HEX = re.compile(r"[+-]?0[xX][0-9A-Fa-f]+\Z")


class DiffEntry(NamedTuple):
    """One difference found by :func:`diff`: a value is None where the name is missing."""

    name: str
    a: float | None
    b: float | None


def _value(text: str, hex_ok: bool) -> float:
    """The number ``text`` spells; ValueError (with why) for anything else."""
    t = text.strip()
    if _HEX.match(t):
        if not hex_ok:
            raise ValueError("hex values only for integer parameters of the vehicle")
        return float(int(t, 16))
    if not _DECIMAL.match(t):
        raise ValueError("not a decimal number")
    v = float(t)
    if not math.isfinite(v):
        raise ValueError("out of range")
    return v


def loads(
    text: str, source: str = "<text>", integer_names: Collection[str] | None = None
) -> dict[str, float]:
    """Parse the text of a ``.param`` file; ``source`` names it in error messages.

    ``integer_names`` are the parameters that take hexadecimal values (those a vehicle
    reports as integers); without it no value may be hex.

    Raises
    ------
    FileFormatError
        ``source:LINE: reason`` for a malformed line, a bad name or value, or a name
        given twice.
    """
    out: dict[str, float] = {}
    first_line: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        fields = line.split()
        where = f"{source}:{lineno}"
        if len(fields) != 2:
            raise FileFormatError(f"{where}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, text_value = fields
        if not _NAME.match(name) or len(name) > MAX_NAME_LEN:
            raise FileFormatError(
                f"{where}: bad parameter name {name!r} (letters, digits, _; ≤ {MAX_NAME_LEN})"
            )
        try:
            value = _value(text_value, integer_names is not None and name in integer_names)
        except ValueError as exc:
            raise FileFormatError(f"{where}: bad value {text_value!r} for {name} ({exc})") from None
        if name in out:
            # A second line for the same name is almost always an editing mistake, and
            # silently keeping one of them would upload a value nobody chose.
            raise FileFormatError(f"{where}: {name} given twice (first at line {first_line[name]})")
        out[name] = value
        first_line[name] = lineno
    return out


def load(path: str | Path, integer_names: Collection[str] | None = None) -> dict[str, float]:
    """Read a ``.param`` file into name → value (``integer_names``: see :func:`loads`).

    Raises
    ------
    FileFormatError
        When the file cannot be read or a line is malformed (see :func:`loads`).
    """
    return loads(read_text(path), source=str(path), integer_names=integer_names)


def read_text(path: str | Path) -> str:
    """The UTF-8 text of a parameter file.

    Raises
    ------
    FileFormatError
        When the file cannot be read or is not text.
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{path}: not a text file: {exc.reason}") from exc


def _format_value(v: float) -> str:
    fixed = f"{v:f}"  # MAVProxy writes %f
    if abs(float(fixed) - v) <= 1e-4 * abs(v):
        return fixed
    return f"{v:.7g}"  # float32 on the link: 7 significant digits are all there is


def dumps(params: Mapping[str, float], comments: Iterable[str] = ()) -> str:
    """Text of a ``.param`` file: ``# comment`` lines first, then sorted ``NAME VALUE``."""
    lines = [f"# {c}".rstrip() for c in comments]
    for name in sorted(params):
        if not _NAME.match(name) or len(name) > MAX_NAME_LEN:
            raise ValueError(f"bad parameter name {name!r}")
        v = float(params[name])
        if not math.isfinite(v):
            raise ValueError(f"{name}: value {v} is not finite")
        lines.append(f"{name:<16.16s} {_format_value(v)}")  # %-16.16s
    return "\n".join(lines) + "\n"


def save(path: str | Path, params: Mapping[str, float], comments: Iterable[str] = ()) -> None:
    """Write ``params`` to ``path`` atomically (temporary file, fsync, rename).

    Raises
    ------
    FileFormatError
        When the file cannot be written.
    """
    text = dumps(params, comments)
    try:
        atomic_write_text(Path(path), text)
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot write: {exc.strerror or exc}") from exc


def diff(a: Mapping[str, float], b: Mapping[str, float], tol: float = 1e-6) -> list[DiffEntry]:
    """Names whose values differ between ``a`` and ``b``, or that only one of them has.

    Values differ when |a − b| > tol·max(1, |a|, |b|): absolute below magnitude 1, relative
    above, so that a %f round trip of either a gain of 0.0005 or a rate of 400 compares
    equal. Sorted by name.
    """
    out = []
    for name in sorted(set(a) | set(b)):
        va, vb = a.get(name), b.get(name)
        if va is None or vb is None:
            out.append(DiffEntry(name, va, vb))
        elif abs(va - vb) > tol * max(1.0, abs(va), abs(vb)):
            out.append(DiffEntry(name, float(va), float(vb)))
    return out
