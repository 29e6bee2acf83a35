"""The continuous transfer function G(s) = N(s)/D(s)·e^(−Td s) of (6.2), shared by
identification (what it estimates) and tuning (what it designs for).

Polynomials are numpy coefficient arrays in descending powers of s, as ``numpy.polyval``
and python-control use them. The model file and the campaign manifest store it as
``{"num": [...], "den": [...], "delay": s}``; ``to_dict`` and ``from_dict`` are the only
conversions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.errors import FileFormatError, UsageError


def trim(p: ArrayLike) -> NDArray[np.float64]:
    """Drop leading zero coefficients (keeping at least one) so degrees are honest."""
    a = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(a)
    return a[nz[0] :] if nz.size else np.zeros(1)


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class ContinuousModel:
    """G(s) = N(s)/D(s)·e^(−Td s), (6.2).

    Parameters
    ----------
    num, den
        N(s) and D(s), descending powers of s (leading zeros are dropped; stored as
        read-only arrays).
    delay
        Td in seconds (≥ 0).

    Raises
    ------
    UsageError
        For non-finite coefficients, a zero numerator or denominator, an improper model or
        a delay that is negative or not finite.
    """

    num: NDArray[np.float64]
    den: NDArray[np.float64]
    delay: float = 0.0

    def __post_init__(self) -> None:
        num, den = trim(self.num), trim(self.den)
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise UsageError("plant coefficients must be finite")
        if not np.any(num) or not np.any(den):
            raise UsageError("plant numerator and denominator must not be zero")
        if num.size > den.size:
            raise UsageError("plant must be proper: deg N(s) > deg D(s)")
        delay = float(self.delay)
        if not (math.isfinite(delay) and delay >= 0.0):
            raise UsageError(f"delay must be a finite number ≥ 0 s, got {self.delay!r}")
        object.__setattr__(self, "num", _frozen(num))
        object.__setattr__(self, "den", _frozen(den))
        object.__setattr__(self, "delay", delay)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ContinuousModel):
            return NotImplemented
        return (
            np.array_equal(self.num, other.num)
            and np.array_equal(self.den, other.den)
            and self.delay == other.delay
        )

    def __hash__(self) -> int:
        return hash((tuple(self.num), tuple(self.den), self.delay))

    def __repr__(self) -> str:
        num, den = self.num.tolist(), self.den.tolist()
        return f"ContinuousModel(num={num}, den={den}, delay={self.delay!r})"

    @property
    def N(self) -> NDArray[np.float64]:
        return self.num

    @property
    def D(self) -> NDArray[np.float64]:
        return self.den

    def __call__(self, s: ArrayLike) -> NDArray[np.complex128]:
        """G(s) with the exact delay factor e^(−Td s)."""
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-self.delay * s)

    def freqresp(self, w: ArrayLike) -> NDArray[np.complex128]:
        """Complex response at angular frequencies ``w`` (rad/s)."""
        return self(1j * np.asarray(w, dtype=float))

    def poles(self) -> NDArray[np.complex128]:
        return np.roots(self.den)

    def zeros(self) -> NDArray[np.complex128]:
        return np.roots(self.num)

    def with_delay(self, delay: float) -> ContinuousModel:
        return ContinuousModel(self.num, self.den, delay)

    def pade(self, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Numerator and denominator of e^(−Td s) ≈ Pn(s)/Pd(s), (order, order) Padé.

        Without delay (or with ``order`` 0) this is 1/1.
        """
        if self.delay == 0.0 or order <= 0:
            return np.ones(1), np.ones(1)
        import control  # python-control loads in a third of a second: only for tuning

        pn, pd = control.pade(self.delay, int(order))
        return np.asarray(pn, dtype=float), np.asarray(pd, dtype=float)

    def rational(self, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """N·Pn / (D·Pd): the plant with its delay replaced by a Padé approximant."""
        pn, pd = self.pade(order)
        return np.polymul(self.num, pn), np.polymul(self.den, pd)

    def to_dict(self) -> dict:
        """``{"num": [...], "den": [...], "delay": s}``, plain JSON types."""
        return {"num": self.num.tolist(), "den": self.den.tolist(), "delay": self.delay}

    @classmethod
    def from_dict(cls, doc: object, source: str = "model") -> ContinuousModel:
        """The model of a ``to_dict`` mapping (``delay`` optional, null meaning 0).

        Raises
        ------
        FileFormatError
            When ``doc`` lacks numeric ``num`` and ``den`` or describes no valid model;
            the message starts with ``source``.
        """
        if not isinstance(doc, Mapping):
            raise FileFormatError(f"{source}: not a continuous model object")
        try:
            num = [float(x) for x in doc["num"]]
            den = [float(x) for x in doc["den"]]
            delay = float(doc.get("delay", 0.0) or 0.0)
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f'{source} needs numeric "num", "den", "delay"') from exc
        try:
            return cls(num, den, delay)
        except UsageError as exc:
            raise FileFormatError(f"{source}: {exc}") from exc


def as_continuous(model: ContinuousModel | Mapping) -> ContinuousModel:
    """``model`` itself, or the model of a ``{"num", "den", "delay"}`` mapping."""
    if isinstance(model, ContinuousModel):
        return model
    return ContinuousModel.from_dict(model)
