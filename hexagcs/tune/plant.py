"""The identified plant G(s) = N(s)/D(s)·e^(−Td s) of (6.2) and its Padé approximation.

Polynomials are numpy coefficient arrays in descending powers of s, as ``numpy.polyval``
and python-control use them. The plant's input is the rate controller's output (virtual
control, %), its output the body rate (rad/s).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexagcs.errors import FileFormatError, UsageError

# Highest Padé order used: beyond about 10 the coefficients of the (n, n) approximant span
# more than 30 decades for typical delays and root finding loses more than it gains.
MAX_PADE_ORDER = 10


def trim(p: ArrayLike) -> NDArray[np.float64]:
    """Drop leading zero coefficients (keeping at least one) so degrees are honest."""
    a = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(a)
    return a[nz[0] :] if nz.size else np.zeros(1)


@dataclass(frozen=True)
class Plant:
    """G(s) = N(s)/D(s)·e^(−Td s), (6.2).

    Parameters
    ----------
    num, den : tuple of float
        N(s) and D(s), descending powers of s.
    delay : float
        Td in seconds (≥ 0).
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    delay: float = 0.0

    def __post_init__(self) -> None:
        num, den = trim(self.num), trim(self.den)
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise UsageError("plant coefficients must be finite")
        if not np.any(num) or not np.any(den):
            raise UsageError("plant numerator and denominator must not be zero")
        if num.size > den.size:
            raise UsageError("plant must be proper: deg N(s) > deg D(s)")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise UsageError(f"delay must be a finite number ≥ 0 s, got {self.delay!r}")
        object.__setattr__(self, "num", tuple(float(x) for x in num))
        object.__setattr__(self, "den", tuple(float(x) for x in den))
        object.__setattr__(self, "delay", float(self.delay))

    @property
    def N(self) -> NDArray[np.float64]:
        return np.array(self.num)

    @property
    def D(self) -> NDArray[np.float64]:
        return np.array(self.den)

    def __call__(self, s: ArrayLike) -> NDArray[np.complex128]:
        """G(s) with the exact delay factor e^(−Td s)."""
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.N, s) / np.polyval(self.D, s) * np.exp(-self.delay * s)

    def with_delay(self, delay: float) -> Plant:
        return Plant(self.num, self.den, delay)

    def pade(self, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Numerator and denominator of e^(−Td s) ≈ Pn(s)/Pd(s), (order, order) Padé.

        Without delay (or with ``order`` 0) this is 1/1.
        """
        if self.delay == 0.0 or order <= 0:
            return np.ones(1), np.ones(1)
        pn, pd = control.pade(self.delay, int(order))
        return np.asarray(pn, dtype=float), np.asarray(pd, dtype=float)

    def rational(self, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """N·Pn / (D·Pd): the plant with its delay replaced by a Padé approximant."""
        pn, pd = self.pade(order)
        return np.polymul(self.N, pn), np.polymul(self.D, pd)


def pade_order(delay: float, omega_max: float, tol_deg: float = 1.0) -> int:
    """Smallest Padé order whose phase error stays below ``tol_deg`` up to ``omega_max``.

    A (n, n) Padé approximant is all-pass like e^(−Td s), so on the imaginary axis only its
    phase is wrong; the error grows with ω·Td. Requiring it small over the band where the
    poles that decide the design live keeps those poles where the quasi-polynomial has them.
    Returns 0 for no delay and at most :data:`MAX_PADE_ORDER`.
    """
    if delay <= 0.0:
        return 0
    w = np.linspace(0.0, omega_max, 400)
    for n in range(1, MAX_PADE_ORDER + 1):
        pn, pd = control.pade(delay, n)
        approx = np.unwrap(np.angle(np.polyval(pn, 1j * w) / np.polyval(pd, 1j * w)))
        if np.max(np.abs(approx + w * delay)) <= math.radians(tol_deg):
            return n
    return MAX_PADE_ORDER


def load_model(path: str | Path) -> tuple[Plant, str | None]:
    """Read a model file written by the identification: the plant and its axis.

    The file is JSON with ``"continuous": {"num": [...], "den": [...], "delay": s}`` and
    usually ``"axis"``; other keys are ignored.

    Raises
    ------
    FileFormatError
        When the file cannot be read or lacks the continuous model.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{path}: not JSON: {exc}") from exc
    cont = data.get("continuous") if isinstance(data, dict) else None
    if not isinstance(cont, dict):
        raise FileFormatError(f'{path}: no "continuous" model object')
    try:
        num = [float(x) for x in cont["num"]]
        den = [float(x) for x in cont["den"]]
        delay = float(cont.get("delay", 0.0) or 0.0)
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f'{path}: "continuous" needs numeric "num", "den", "delay"') from exc
    try:
        plant = Plant(tuple(num), tuple(den), delay)
    except UsageError as exc:
        raise FileFormatError(f"{path}: {exc}") from exc
    axis = data.get("axis")
    return plant, (str(axis) if axis is not None else None)
