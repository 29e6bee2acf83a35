"""The identified plant G(s) = N(s)/D(s)·e^(−Td s) of (6.2), its Padé order, and model files.

``Plant`` is ``hexagcs.continuous.ContinuousModel``, the type identification returns. The
plant's input is the rate controller's output (virtual control, %), its output the body
rate (rad/s).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np

from hexagcs.continuous import ContinuousModel, trim
from hexagcs.errors import FileFormatError

__all__ = ["MAX_PADE_ORDER", "Plant", "load_model", "numerical_trouble", "pade_order", "trim"]

#: Fastest pole or zero (rad/s) a rate plant is taken to have: 10⁶ rad/s is some 400 times
#: the fastest loop rate hexagcs tunes for, so a root beyond it is a coefficient that lost
#: its meaning (a leading 1e-300), not dynamics a rate loop can see or place.
MAX_ROOT_RAD_S = 1e6
#: Largest |G(jω)| (rad/s per unit of output) over the band a rate loop works in.
MAX_GAIN = 1e9
_BAND = np.logspace(-2, 5, 141)

# Highest Padé order used: beyond about 10 the coefficients of the (n, n) approximant span
# more than 30 decades for typical delays and root finding loses more than it gains.
MAX_PADE_ORDER = 10


#: The plant (6.2) is the continuous model identification returns: one type.
Plant = ContinuousModel


def pade_order(delay: float, omega_max: float, tol_deg: float = 1.0) -> int:
    """Smallest Padé order whose phase error stays below ``tol_deg`` up to ``omega_max``.

    A (n, n) Padé approximant is all-pass like e^(−Td s), so on the imaginary axis only its
    phase is wrong; the error grows with ω·Td. Requiring it small over the band where the
    poles that decide the design live keeps those poles where the quasi-polynomial has them.
    Returns 0 for no delay, or one whose whole phase up to ``omega_max`` is within
    ``tol_deg`` (a fitted delay at its lower bound, 1e-24 s: its approximant's pole at
    −2/Td made every closed-loop polynomial overflow), and at most :data:`MAX_PADE_ORDER`.
    """
    if delay <= 0.0 or omega_max * delay <= math.radians(tol_deg):
        return 0
    w = np.linspace(0.0, omega_max, 400)
    for n in range(1, MAX_PADE_ORDER + 1):
        pn, pd = control.pade(delay, n)
        approx = np.unwrap(np.angle(np.polyval(pn, 1j * w) / np.polyval(pd, 1j * w)))
        if np.max(np.abs(approx + w * delay)) <= math.radians(tol_deg):
            return n
    return MAX_PADE_ORDER


def numerical_trouble(plant: Plant) -> str | None:
    """Why ``plant`` is no rate plant hexagcs can design for in floating point, or None.

    Refused: roots that are not finite or faster than :data:`MAX_ROOT_RAD_S`, and a
    frequency response of (6.2) that is not finite or above :data:`MAX_GAIN` over
    0.01–10⁵ rad/s. Such a model (``num [1e300, 1e300]``, ``den [1e-300, 1, 1]``) makes the
    pole placement and the flown step meaningless numbers or linear-algebra errors.
    """
    with np.errstate(all="ignore"):
        num = plant.num / plant.den[0]
        den = plant.den / plant.den[0]
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            return "its coefficients overflow once divided by the leading one of D(s)"
        for what, poly in (("pole", den), ("zero", num)):
            roots = np.roots(poly) if poly.size > 1 else np.zeros(0)
            if roots.size and not np.all(np.isfinite(roots)):
                return f"a {what} is not finite"
            if roots.size and np.max(np.abs(roots)) > MAX_ROOT_RAD_S:
                return (
                    f"a {what} at {np.max(np.abs(roots)):.3g} rad/s, beyond "
                    f"{MAX_ROOT_RAD_S:g} rad/s: no rate plant; are the coefficients scaled?"
                )
        gain = np.abs(np.polyval(num, 1j * _BAND) / np.polyval(den, 1j * _BAND))
    if not np.all(np.isfinite(gain)) or np.max(gain) > MAX_GAIN:
        return (
            f"|G(jω)| reaches {np.max(gain):.3g} between 0.01 and 1e5 rad/s, beyond "
            f"{MAX_GAIN:g}: no rate plant; are the coefficients scaled?"
        )
    return None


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
    plant = ContinuousModel.from_dict(cont, f'{path}: "continuous"')
    axis = data.get("axis")
    return plant, (str(axis) if axis is not None else None)
