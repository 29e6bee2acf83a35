"""Spectral estimates: Welch PSD, squared coherence (5.1) and the H1 frequency response."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

#: Coherence below this is not trusted in the non-parametric frequency response.
COHERENCE_THRESHOLD = 0.6


def default_nperseg(n: int) -> int:
    """Segment length: about 8 segments (15 averages with 50 % overlap), at least 256."""
    return int(min(n, max(256, n // 8)))


def psd(x: np.ndarray, fs: float, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch power spectral density (Hann window, 50 % overlap).

    Returns
    -------
    f, Pxx
        Frequencies in Hz and the PSD in units²/Hz.
    """
    x = np.asarray(x, dtype=float)
    return signal.welch(x, fs=fs, nperseg=nperseg or default_nperseg(x.size), detrend="constant")


def coherence(
    x: np.ndarray, y: np.ndarray, fs: float, nperseg: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Squared coherence (5.1), Cxy = |Pxy|² / (Pxx·Pyy), between 0 and 1.

    The thesis prints the numerator as P²xy; it is the squared magnitude of the cross
    spectrum. Used between the excitation and the virtual control (Fig. 5.5) or between
    input and output.
    """
    x = np.asarray(x, dtype=float)
    nper = nperseg or default_nperseg(x.size)
    f, pxx = signal.welch(x, fs=fs, nperseg=nper)
    _, pyy = signal.welch(y, fs=fs, nperseg=nper)
    _, pxy = signal.csd(x, y, fs=fs, nperseg=nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        cxy = np.abs(pxy) ** 2 / (pxx * pyy)
    return f, np.nan_to_num(np.clip(cxy, 0.0, 1.0))


@dataclass
class FrequencyResponse:
    """A non-parametric frequency response estimate.

    Attributes
    ----------
    f
        Frequencies in Hz.
    H
        Complex response H1 = Puy/Puu.
    coherence
        Squared input–output coherence (5.1) at ``f``.
    mask
        True where ``coherence >= threshold``: only there is H1 trusted.
    threshold
        The coherence threshold used for ``mask``.
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    mask: np.ndarray
    threshold: float


def frequency_response(
    u: np.ndarray,
    y: np.ndarray,
    fs: float,
    nperseg: int | None = None,
    threshold: float = COHERENCE_THRESHOLD,
) -> FrequencyResponse:
    """H1 estimate from input ``u`` to output ``y``: cross spectrum over input spectrum.

    H1 is unbiased by output noise but biased by noise on the input; the coherence mask marks
    where both kinds of noise are small compared with the excited response.
    """
    u = np.asarray(u, dtype=float)
    nper = nperseg or default_nperseg(u.size)
    f, puu = signal.welch(u, fs=fs, nperseg=nper)
    _, puy = signal.csd(u, y, fs=fs, nperseg=nper)  # conj(U)·Y: the ratio is Y/U
    _, cxy = coherence(u, y, fs, nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(puu > 0, puy / puu, np.nan + 0j)
    return FrequencyResponse(f=f, H=h, coherence=cxy, mask=cxy >= threshold, threshold=threshold)


def disturbance_share(
    x: np.ndarray,
    y: np.ndarray,
    fs: float,
    band_hz: tuple[float, float],
    nperseg: int | None = None,
) -> float:
    """Share of the output's variance within ``band_hz`` that the input ``x`` does not
    explain: ∫(1 − Cxy)·Pyy df / ∫Pyy df over the band, Cxy the squared coherence (5.1).

    With the known excitation as ``x`` (not the controller output, which carries the fed-back
    disturbance too) this is the part of the response the wind, turbulence and sensor noise
    made: 0 for a record the excitation alone drove, towards 1 for one the disturbance did.
    NaN when the band holds no output power.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    # Averages make the estimate: a single segment has a coherence of 1 at every frequency.
    nper = nperseg or max(16, x.size // 8)
    f, pyy = signal.welch(y, fs=fs, nperseg=nper)
    _, cxy = coherence(x, y, fs, nper)
    sel = (f >= band_hz[0]) & (f <= band_hz[1])
    total = float(np.sum(pyy[sel]))
    if not total > 0.0:
        return float("nan")
    return float(np.sum((1.0 - cxy[sel]) * pyy[sel]) / total)
