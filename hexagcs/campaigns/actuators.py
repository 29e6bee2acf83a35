"""What the actuators delivered: virtual controls recovered from the motor outputs.

A rate controller's output (hexa-sitl's virtual controls of (4.16)) is what the loop asked
for. When a motor sits at its limit the mixer clips it, and the torque the vehicle gets is
less than the output says: a linear model from the logged output to the rate then takes
the clipping in as if it were dynamics. Where the log also holds the motor outputs and the
mixer is linear, the mixer is fitted from the records where no motor was at a limit, and
the controls the motors actually delivered are recovered from every record by its
pseudo-inverse. While nothing clips they equal the logged ones.

Pure functions on arrays; the dataset cutter (:mod:`hexagcs.campaigns.datasets`) reads
the log and calls them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A motor output within this fraction of its range from an end counts as at its limit.
LIMIT_MARGIN = 0.002
#: The mixer is taken as linear when the fit leaves at most this fraction of the output
#: range as RMS residual (hexa-sitl logs whole microseconds: 0.03 % of 1000 µs).
LINEAR_TOLERANCE = 0.005
#: An output channel whose mixer row is smaller than this fraction of the largest row
#: drives no motor (unused channels of an eight-channel record).
UNUSED_ROW = 1e-3


@dataclass(frozen=True)
class MixerFit:
    """A linear mixer fitted from a log: outputs ≈ offset + matrix · controls.

    Attributes
    ----------
    matrix
        (motors, controls): each motor output's weight per control, output units per
        control unit.
    offset
        (motors,): each output at zero controls.
    used
        (motors,): the channels that drive a motor.
    residual
        RMS of the fit over the records it was fitted on, output units.
    span
        The output range (high − low) the fit was judged against.
    n_fit
        Records it was fitted on (no motor at a limit).
    """

    matrix: np.ndarray
    offset: np.ndarray
    used: np.ndarray
    residual: float
    span: float
    n_fit: int

    @property
    def linear(self) -> bool:
        """The fit explains the outputs to :data:`LINEAR_TOLERANCE` of their range."""
        return bool(self.residual <= LINEAR_TOLERANCE * self.span)


def at_limit(outputs: np.ndarray, low: float, high: float) -> np.ndarray:
    """(records, motors) bool: each output at (within :data:`LIMIT_MARGIN` of) a limit."""
    margin = LIMIT_MARGIN * (high - low)
    outputs = np.asarray(outputs, dtype=float)
    return (outputs <= low + margin) | (outputs >= high - margin)


def fit_mixer(
    controls: np.ndarray, outputs: np.ndarray, low: float, high: float
) -> MixerFit | None:
    """Least-squares linear mixer from records of controls and motor outputs.

    Parameters
    ----------
    controls
        (records, k): the logged controls (e.g. roll, pitch, yaw, throttle).
    outputs
        (records, m): the motor outputs of the same records (e.g. PWM, µs).
    low, high
        The outputs' limits.

    Returns
    -------
    MixerFit or None
        None when too few records have every used motor away from its limits.
    """
    c = np.asarray(controls, dtype=float)
    o = np.asarray(outputs, dtype=float)
    if c.ndim != 2 or o.ndim != 2 or c.shape[0] != o.shape[0]:
        raise ValueError(f"controls {c.shape} and outputs {o.shape} must be (records, n)")
    used = np.ptp(o, axis=0) > 0 if o.shape[0] else np.zeros(o.shape[1], dtype=bool)
    clear = ~np.any(at_limit(o[:, used], low, high), axis=1)
    k = c.shape[1]
    if np.count_nonzero(clear) < 10 * (k + 1) or not used.any():
        return None
    x = np.column_stack((np.ones(np.count_nonzero(clear)), c[clear]))
    coef, *_ = np.linalg.lstsq(x, o[clear], rcond=None)
    offset, matrix = coef[0], coef[1:].T
    rows = np.linalg.norm(matrix, axis=1)
    used &= rows > UNUSED_ROW * max(float(rows.max()), 1e-300)
    resid = o[clear][:, used] - x @ coef[:, used]
    return MixerFit(matrix=matrix, offset=offset, used=used,
                    residual=float(np.sqrt(np.mean(resid**2))), span=float(high - low),
                    n_fit=int(np.count_nonzero(clear)))  # fmt: skip


def achieved_controls(fit: MixerFit, outputs: np.ndarray) -> np.ndarray:
    """The controls the motors delivered, from their outputs through the mixer's inverse.

    Each record's controls are the least-squares solution of outputs = offset + matrix·c
    over the used motors: with every motor away from its limits that is the logged
    record; with one clipped, the torque and thrust its outputs still make.

    Returns
    -------
    ndarray
        (records, k), equal to the logged controls where no motor was at a limit.
    """
    o = np.asarray(outputs, dtype=float)[:, fit.used]
    m = fit.matrix[fit.used]
    return np.linalg.lstsq(m, (o - fit.offset[fit.used]).T, rcond=None)[0].T


def delivered_controls(
    fit: MixerFit, controls: np.ndarray, outputs: np.ndarray, low: float, high: float
) -> tuple[np.ndarray, np.ndarray]:
    """The logged controls, with those of the records where a motor sat at a limit
    replaced by what the motors delivered (:func:`achieved_controls`).

    The logged values stay where nothing clipped because the outputs are quantised (whole
    microseconds) and the controls are not.

    Returns
    -------
    controls, clipped
        (records, k) and the (records,) mask of records with a used motor at a limit.
    """
    c = np.array(controls, dtype=float)
    o = np.asarray(outputs, dtype=float)
    clipped = np.any(at_limit(o[:, fit.used], low, high), axis=1)
    if clipped.any():
        c[clipped] = achieved_controls(fit, o[clipped])
    return c, clipped
