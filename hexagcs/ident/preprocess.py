"""Identification data and its preparation: detrending, zero-phase low-pass, resampling.

The thesis (section 5.3.1) detrends the data and filters it with a 10th-order Butterworth
low-pass, 5 Hz for roll and pitch and 2 Hz for yaw, applied forwards and backwards
(MATLAB ``filtfilt``) so the filter adds no phase lag.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from hexagcs.ident.errors import IdentError

#: Low-pass cut-off per axis used by the thesis (Hz).
DEFAULT_CUTOFF_HZ = {"roll": 5.0, "pitch": 5.0, "yaw": 2.0}
#: Excitation band per axis: the chirp range of Table 5.1 (Hz).
DEFAULT_BAND_HZ = {"roll": (0.1, 5.0), "pitch": (0.1, 5.0), "yaw": (0.1, 2.0)}
#: Fewer samples than this cannot give a meaningful model or spectrum.
MIN_SAMPLES = 50
# Sample intervals may jitter by this fraction of Ts (float rounding of logged times).
_RATE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class IdData:
    """One input–output record with a uniform sample time.

    Parameters
    ----------
    t
        Sample times in seconds, uniform.
    u
        Input (e.g. the virtual control of one axis).
    y
        Output (e.g. the angular rate of the same axis, rad/s).
    Ts
        Sample time in seconds; inferred from ``t`` when not given.
    name
        Free label, e.g. the file it came from.
    axis
        ``"roll"``, ``"pitch"``, ``"yaw"`` or None.
    hold_ts
        How long the input was held between changes, when that is shorter than ``Ts``: a
        record resampled down from a faster zero-order-hold rate (a campaign dataset cut at
        20 Hz from the 60 Hz loop, or ``resample``). 0: the input was held for ``Ts``
        (MATLAB's InterSample ``'zoh'``). ``identify`` corrects the continuous models'
        delay by half the difference (see ``pipeline.intersample_delay``).
    at_trim
        True when u and y are already deviations from the operating point: a record that
        starts in trimmed hover, where the rate is zero and the virtual control at its trim
        (zero for a balanced vehicle), as the campaign datasets do. ``detrend="auto"`` then
        removes nothing.
    r
        The known excitation at the same samples (a campaign dataset's ``exc``), or None.
        The closed-loop methods use it as instrument (:mod:`hexagcs.ident.closedloop`);
        preparation treats it as it treats u.
    u_logged
        The controller output as the vehicle logged it, where ``u`` is what the motors
        delivered instead (the two differ where a motor sat at its limit; see
        :mod:`hexagcs.campaigns.actuators`), or None. ``identify`` fits both and keeps the
        input whose models validate better.
    ref
        The rate loop's target at the same samples (a campaign dataset's ``ref``), or
        None. Where the excitation was flown with the sticks (no ``exc``) it is the
        instrument of the autopilots' grey boxes (:mod:`hexagcs.autopilots.px4.plant`).
    loop
        The onboard controller the record was flown with
        (:class:`hexagcs.ident.closedloop.KnownLoop`), or None.
    noise
        The logged rate's noise spectrum at the log's own rate, (frequencies Hz, one-sided
        densities), from above the rate loop's reach (a campaign dataset's ``noise_f`` and
        ``noise_psd``: :func:`hexagcs.campaigns.datasets.rate_noise_spectrum`), or None.
        PX4's design flies its candidates with that noise
        (:mod:`hexagcs.autopilots.px4.plant`).
    filter_hz
        The low-pass the experiment suggests (a campaign dataset's ``filter_hz``, the
        mission's); 0 for none. ``identify`` uses it when no cut-off is given.
    detrended
        What ``prepare`` removed from u and y (``"constant"``, ``"linear"``), None for
        nothing. The fits then estimate the record's input and output offsets again
        (``validate.compare``), because the means of a finite record are not its operating
        point.

    Raises
    ------
    IdentError
        For mismatched lengths, fewer than ``MIN_SAMPLES`` samples, NaN or inf values, or
        sample times that are not uniform or disagree with ``Ts``.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    Ts: float = 0.0
    name: str = ""
    axis: str | None = None
    at_trim: bool = False
    hold_ts: float = 0.0
    detrended: str | None = None
    r: np.ndarray | None = None
    loop: object | None = None
    filter_hz: float = 0.0
    u_logged: np.ndarray | None = None
    ref: np.ndarray | None = None
    noise: tuple[np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        label = f"{self.name}: " if self.name else ""
        arrays = {}
        for key in ("t", "u", "y", "r", "u_logged", "ref"):
            if key in ("r", "u_logged", "ref") and getattr(self, key) is None:
                continue
            arr = np.asarray(getattr(self, key), dtype=float)
            if arr.ndim > 1:
                arr = np.squeeze(arr)  # a column or row vector is fine
            # Contiguous, so the numbers do not depend on where they are computed: a
            # strided view and its pickled copy in a worker take different SIMD paths.
            arr = np.ascontiguousarray(arr)
            if arr.ndim != 1:
                raise IdentError(f"{label}{key} must be one-dimensional, got shape {arr.shape}")
            arrays[key] = arr
        n = {k: v.size for k, v in arrays.items()}
        if len(set(n.values())) != 1:
            raise IdentError(
                f"{label}t, u, y"
                + (", r" if "r" in n else "")
                + (", u_logged" if "u_logged" in n else "")
                + (", ref" if "ref" in n else "")
                + " differ in length ("
                + ", ".join(str(v) for v in n.values())
                + ")"
            )
        if n["t"] < MIN_SAMPLES:
            raise IdentError(f"{label}too little data: {n['t']} samples, need {MIN_SAMPLES}")
        for key, arr in arrays.items():
            bad = ~np.isfinite(arr)
            if bad.any():
                raise IdentError(
                    f"{label}{key} has {int(bad.sum())} NaN/inf samples "
                    f"(first at index {int(np.flatnonzero(bad)[0])})"
                )
        dt = np.diff(arrays["t"])
        ts_data = float(np.median(dt))
        if ts_data <= 0:
            raise IdentError(f"{label}sample times do not increase")
        if np.max(np.abs(dt - ts_data)) > _RATE_TOLERANCE * ts_data:
            worst = int(np.argmax(np.abs(dt - ts_data)))
            raise IdentError(
                f"{label}non-uniform sampling: interval {dt[worst]:.6g} s at index {worst}, "
                f"median {ts_data:.6g} s (resample first)"
            )
        ts = float(self.Ts) if self.Ts else ts_data
        if abs(ts - ts_data) > _RATE_TOLERANCE * ts:
            raise IdentError(f"{label}Ts = {ts:.6g} s but the time stamps say {ts_data:.6g} s")
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "Ts", ts)

    @classmethod
    def from_arrays(
        cls, u: np.ndarray, y: np.ndarray, Ts: float, *, t0: float = 0.0, **kw
    ) -> IdData:
        """Build from ``u`` and ``y`` sampled every ``Ts`` seconds starting at ``t0``."""
        t = t0 + Ts * np.arange(np.asarray(u).size)
        return cls(t=t, u=u, y=y, Ts=Ts, **kw)

    @property
    def N(self) -> int:
        return int(self.t.size)

    @property
    def fs(self) -> float:
        return 1.0 / self.Ts

    def with_signals(self, u: np.ndarray, y: np.ndarray, r: np.ndarray | None = None) -> IdData:
        """The record with new u and y (and r, when it has one: ``r`` is then required).

        ``u_logged`` and ``ref`` are dropped: they describe the old signals.
        """
        if self.r is not None and r is None:
            raise ValueError("with_signals: this record has an excitation r, pass its new values")
        r_new = r if self.r is not None else None
        return replace(self, u=u, y=y, r=r_new, u_logged=None, ref=None)

    def _map(self, fn) -> IdData:
        """u, y (and r) each passed through ``fn``."""
        return self.with_signals(fn(self.u), fn(self.y), None if self.r is None else fn(self.r))


def check_same_rate(*records: IdData) -> None:
    """Raise IdentError unless all records share one sample time."""
    ts = [r.Ts for r in records]
    if any(abs(x - ts[0]) > _RATE_TOLERANCE * ts[0] for x in ts):
        names = ", ".join(f"{r.name or 'data'} {1 / r.Ts:.4g} Hz" for r in records)
        raise IdentError(f"mismatched sample rates: {names} (resample to one rate)")


def detrend(data: IdData, kind: str = "constant") -> IdData:
    """Remove the mean (``kind="constant"``) or a straight line (``"linear"``) from u and y.

    Operating-point offsets are not part of the linear models (5.2)–(5.11), so they are
    removed before estimation, as MATLAB ``detrend`` does.
    """
    if kind not in ("constant", "linear"):
        raise IdentError(f"detrend kind must be 'constant' or 'linear', got {kind!r}")
    return data._map(lambda x: signal.detrend(x, type=kind))


def auto_detrend(data: IdData, kind: str | None) -> str | None:
    """The detrend ``prepare`` should apply: ``kind`` itself unless it is ``"auto"``.

    ``"auto"`` removes nothing from a record marked ``at_trim`` and the means otherwise.
    The rate dynamics are nearly an integrator (the rotational damping a_R/I_xx of (3.34)
    is tiny), and for an integrator the mean of u over a short record is a poor estimate
    of the trim: the response to the error grows linearly over the record. On a 2.4 s
    doublet the mean differs from the trim by a percent of full control, which integrates
    to a drift of the order of the response itself. A record known to start at the trim
    has nothing to remove.
    """
    if kind != "auto":
        return kind
    return None if data.at_trim else "constant"


def lowpass(data: IdData, cutoff_hz: float, order: int = 10) -> IdData:
    """Zero-phase Butterworth low-pass of u and y (thesis §5.3.1: 10th order, 5 Hz / 2 Hz).

    The filter runs in second-order sections because a 10th-order transfer function at a
    cut-off far below Nyquist is numerically unusable in direct form; forwards–backwards
    filtering squares the magnitude response and cancels the phase.

    Raises
    ------
    IdentError
        If the cut-off is not below the Nyquist frequency.
    """
    nyq = 0.5 * data.fs
    if not 0.0 < cutoff_hz < nyq:
        raise IdentError(f"low-pass cut-off {cutoff_hz:g} Hz must lie in (0, {nyq:g}) Hz")
    sos = signal.butter(order, cutoff_hz, btype="low", fs=data.fs, output="sos")
    return data._map(lambda x: signal.sosfiltfilt(sos, x))


def resample(data: IdData, fs: float) -> IdData:
    """Resample to the rate ``fs`` (Hz) on a uniform grid starting at ``data.t[0]``.

    When the rate goes down, an 8th-order zero-phase Butterworth at 80 % of the new Nyquist
    frequency removes what would alias; values in between samples are linearly interpolated,
    which keeps non-integer rate ratios simple.
    """
    if fs <= 0:
        raise IdentError(f"resampling rate must be positive, got {fs:g} Hz")
    u, y, r = data.u, data.y, data.r
    if fs < data.fs:
        sos = signal.butter(8, 0.8 * 0.5 * fs, fs=data.fs, output="sos")
        u, y = signal.sosfiltfilt(sos, u), signal.sosfiltfilt(sos, y)
        r = None if r is None else signal.sosfiltfilt(sos, r)
    ts = 1.0 / fs
    t = data.t[0] + ts * np.arange(int(np.floor((data.t[-1] - data.t[0]) / ts + 1e-9)) + 1)
    held = data.hold_ts or data.Ts
    return IdData(
        t=t, u=np.interp(t, data.t, u), y=np.interp(t, data.t, y), Ts=ts,
        name=data.name, axis=data.axis, hold_ts=held if held < ts else 0.0,
        detrended=data.detrended, r=None if r is None else np.interp(t, data.t, r),
        loop=data.loop,
    )  # fmt: skip


def split(data: IdData, fraction: float = 2.0 / 3.0) -> tuple[IdData, IdData]:
    """Split into estimation (first ``fraction``) and validation (the rest) records."""
    if not 0.0 < fraction < 1.0:
        raise IdentError(f"split fraction must be in (0, 1), got {fraction:g}")
    k = int(round(fraction * data.N))

    def part(sl: slice, tag: str) -> IdData:
        name = f"{data.name}[{tag}]" if data.name else tag
        r = None if data.r is None else data.r[sl]
        logged = None if data.u_logged is None else data.u_logged[sl]
        ref = None if data.ref is None else data.ref[sl]
        return replace(data, t=data.t[sl], u=data.u[sl], y=data.y[sl], r=r, name=name,
                       u_logged=logged, ref=ref)  # fmt: skip

    return part(slice(0, k), "est"), part(slice(k, None), "val")


def check_excitation(
    data: IdData, band_hz: tuple[float, float], min_fraction: float = 0.01
) -> float:
    """Fraction of the (detrended) input's power inside ``band_hz``.

    Raises
    ------
    IdentError
        If the input is constant, or less than ``min_fraction`` of its power lies in the band:
        no model can be identified where the input has no power (thesis §5.2.1).
    """
    u = signal.detrend(data.u, type="linear")
    if not np.any(np.abs(u) > 1e-12 * max(1.0, float(np.max(np.abs(data.u))))):
        raise IdentError(f"{data.name or 'data'}: the input is constant, no excitation")
    nper = min(data.N, 1024)
    f, p = signal.welch(u, fs=data.fs, nperseg=nper)
    lo, hi = band_hz
    inband = (f >= lo) & (f <= hi)
    total = float(np.sum(p))
    frac = float(np.sum(p[inband]) / total) if total > 0 else 0.0
    if frac < min_fraction:
        raise IdentError(
            f"{data.name or 'data'}: no excitation in {lo:g}–{hi:g} Hz "
            f"({100 * frac:.2g} % of the input power)"
        )
    return frac


def prepare(
    data: IdData,
    *,
    cutoff_hz: float | None = None,
    filter_order: int = 10,
    detrend_kind: str | None = "constant",
) -> IdData:
    """Detrend then low-pass as in the thesis; the cut-off defaults per axis (5 or 2 Hz).

    The default removes the means (MATLAB's ``detrend`` of iddata): the trim of the virtual
    control and any rate bias. For a record that starts at rest around a zero operating point,
    ``detrend_kind=None`` is better: with slow poles, the mean of a finite record of y is not
    the steady-state response to the mean of u, and subtracting both breaks y = G·u.

    ``cutoff_hz=0`` skips the filter; a cut-off at or above Nyquist skips it too, as there is
    nothing left to remove.
    """
    detrend_kind = auto_detrend(data, detrend_kind)
    out = replace(detrend(data, detrend_kind), detrended=detrend_kind) if detrend_kind else data
    if cutoff_hz is None:
        cutoff_hz = DEFAULT_CUTOFF_HZ.get(data.axis or "", 5.0)
    if cutoff_hz and cutoff_hz < 0.5 * data.fs:
        out = lowpass(out, cutoff_hz, filter_order)
    return out
