"""One message type's record layout, and the conversion of values into its fields.

Values come in physical units; scaled format characters (``c``/``C``/``e``/``E``
hundredths, ``L`` 1e-7 degrees) are stored as rounded scaled integers, text as UTF-8, ``a``
as 32 int16. :class:`Message` packs one record; :func:`column` converts a whole column for
the structured array of a block of records.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sitl.dataflash.formats import FORMATS, HEAD1, HEAD2


class Message:
    """Layout and packers of one message type (internal)."""

    def __init__(self, msg_id: int, name: str, fields: Sequence[tuple[str, str, str, str]]):
        self.id = msg_id
        self.name = name
        self.labels = tuple(f[0] for f in fields)
        self.format = "".join(f[1] for f in fields)
        self.units = "".join(f[2] for f in fields)
        self.mults = "".join(f[3] for f in fields)
        self.header = bytes((HEAD1, HEAD2, msg_id))
        self.struct = struct.Struct("<3s" + "".join(FORMATS[c][0] for c in self.format))
        self.length = self.struct.size
        self.dtype = np.dtype(
            [("hdr", "u1", (3,))] + [(f"f{i}", FORMATS[c][1]) for i, c in enumerate(self.format)]
        )
        assert self.dtype.itemsize == self.length
        # Fields that need converting before struct packing: scaled integers, text, arrays.
        self.conv = [
            (i, _converter(c, label))
            for i, (label, c) in enumerate(zip(self.labels, self.format, strict=True))
            if FORMATS[c][2] is not None or FORMATS[c][3] in ("str", "array")
        ]
        self.described = False

    def spec(self) -> tuple:
        return (self.labels, self.format, self.units, self.mults)

    def pack(self, values: Sequence[Any]) -> bytes:
        """Pack one record, header included, converting values as :meth:`write_many` does."""
        packed = values
        try:
            if self.conv:
                packed = list(values)
                for i, conv in self.conv:
                    packed[i] = conv(packed[i])
            return self.struct.pack(self.header, *packed)
        except (struct.error, TypeError, OverflowError, ValueError, IndexError):
            # Slow path for ints given as floats, numpy scalars, wrong arity or bad ranges:
            # convert every field and report the offending one by name.
            return self.struct.pack(self.header, *self.convert_all(values))

    def convert_all(self, values: Sequence[Any]) -> list:
        if len(values) != len(self.format):
            raise ValueError(
                f"{self.name}: {len(values)} values for {len(self.format)} fields {self.labels}"
            )
        return [
            _converter(c, label)(v)
            for label, c, v in zip(self.labels, self.format, values, strict=True)
        ]


def _int_range(dtype: np.dtype) -> tuple[int, int]:
    info = np.iinfo(dtype.base if dtype.subdtype else dtype)
    return int(info.min), int(info.max)


def _converter(c: str, label: str) -> Callable[[Any], Any]:
    """Return the function turning one physical value into what struct packs for ``c``."""
    code, dtype, scale, kind = FORMATS[c]
    if kind == "float":
        return float
    if kind == "str":

        def conv_str(v: Any) -> bytes:
            return v if isinstance(v, bytes) else str(v).encode("utf-8")

        return conv_str
    lo, hi = _int_range(dtype)
    if kind == "array":

        def conv_array(v: Any) -> bytes:
            a = np.asarray(v)
            if a.shape != (32,):
                raise ValueError(f"{label}: format 'a' takes 32 values, got shape {a.shape}")
            return _to_int_array(a, lo, hi, None, label).astype("<i2").tobytes()

        return conv_array

    def conv_int(v: Any) -> int:
        if scale is None and isinstance(v, int | np.integer) and not isinstance(v, bool):
            x = int(v)
        else:
            f = float(v)
            if scale is not None:
                f *= scale
            if f != f or f in (float("inf"), float("-inf")):
                raise ValueError(f"{label}: cannot store {v!r} in integer format {c!r}")
            # round() on a float rounds half to even, as np.rint does in write_many.
            x = round(f)
        if not lo <= x <= hi:
            raise ValueError(f"{label}: {v!r} out of range for format {c!r}")
        return x

    return conv_int


def _to_int_array(a: np.ndarray, lo: int, hi: int, scale: float | None, label: str) -> np.ndarray:
    """Vectorised counterpart of the integer converter: scale, round, range-check."""
    if scale is None and a.dtype.kind in "iub":
        if a.size and a.dtype.kind != "b":
            if int(a.min()) < lo or int(a.max()) > hi:
                raise ValueError(f"{label}: values out of range [{lo}, {hi}]")
        return a
    f = np.asarray(a, dtype=np.float64)
    if scale is not None:
        f = f * scale
    f = np.rint(f)
    if f.size:
        fmin, fmax = f.min(), f.max()
        if not (np.isfinite(fmin) and np.isfinite(fmax)):
            raise ValueError(f"{label}: non-finite values cannot be stored as integers")
        if fmin < lo or fmax > hi:
            raise ValueError(f"{label}: values out of range [{lo}, {hi}]")
    return f


def column(c: str, col: Any, label: str, n: int) -> np.ndarray:
    """Convert one column for assignment into the structured record array."""
    code, dtype, scale, kind = FORMATS[c]
    a = np.asarray(col)
    if kind == "array":
        if a.shape != (n, 32):
            raise ValueError(f"{label}: format 'a' column must have shape ({n}, 32)")
    elif a.shape != (n,):
        raise ValueError(f"{label}: column of shape {a.shape}, expected ({n},)")
    if kind == "float":
        return a
    if kind == "str":
        if a.dtype.kind == "U":
            return np.char.encode(a, "utf-8")
        if a.dtype.kind == "S":
            return a
        return np.array([_converter(c, label)(v) for v in a.tolist()], dtype=dtype)
    lo, hi = _int_range(dtype)
    return _to_int_array(a, lo, hi, scale, label)
