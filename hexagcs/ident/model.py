"""The common result of every model structure (the continuous model is
``hexagcs.continuous.ContinuousModel``, shared with tuning)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hexagcs.continuous import ContinuousModel

__all__ = ["ContinuousModel", "Model"]


@dataclass
class Model:
    """A linear model ``A y = B/F u + C/D e`` with polynomials in powers of z⁻¹.

    This is the general polynomial form of which ARX, ARMAX, OE and BJ are special cases
    (Ljung's notation, the one MATLAB prints): ``a = [1, a1, ..., a_na]``; ``b`` starts with
    ``nk`` zeros, ``b = [0, ..., 0, b_nk, ...]``; ``c``, ``d`` and ``f`` are monic.

    Parameters
    ----------
    structure
        ``"arx"``, ``"armax"``, ``"oe"``, ``"bj"`` or ``"process"``.
    orders
        The orders as named by MATLAB (``na``, ``nb``, ``nc``, ``nd``, ``nf``, ``nk``), or for a
        process model ``{"type": "P2DZ", "poles": 2, "zero": 1, "delay": 1}``.
    Ts
        Sample time in seconds.
    params
        The estimated parameter vector, named by ``param_names``. For a process model these
        are the continuous parameters (K, Tp1, ..., Tz, Td).
    covariance
        Covariance of ``params``: λ(ΦᵀΦ)⁻¹ for least squares, λ(JᵀJ)⁻¹ with the Jacobian of
        the prediction errors otherwise.
    noise_variance
        λ = ‖ε‖² / (N − d), the innovations variance with ``d`` estimated parameters.
    loss
        V = ‖ε‖² / N on the estimation data.
    n_samples
        Number of prediction errors the loss was computed from.
    continuous
        The continuous equivalent (ZOH) or, for a process model, the estimated model.
    fit_est, fit_sim, fit_pred
        Fit % on the estimation data (simulation), and on validation data by simulation and
        by k-step-ahead prediction (``k_pred`` steps).
    fit_initial
        How the fits' model output started (``validate.INITIAL_LABELS``): ``"state+offsets"``
        when the initial state and constant input and output offsets were estimated.
    converged
        False when an iterative search stopped at its evaluation limit; None for least squares.
    unstable
        G has a pole outside the unit circle.
    diverges
        Unstable, and its simulation over a record runs away (a fit under −100 %); its
        ``fit_est`` and ``fit_sim`` are then judged over windows (``fit_window``).
    fit_window
        For an unstable model, the validation simulation fit over short windows, each from
        its own initial state (``closedloop.window_fit``).
    """

    structure: str
    orders: dict
    Ts: float
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray = field(default_factory=lambda: np.ones(1))
    d: np.ndarray = field(default_factory=lambda: np.ones(1))
    f: np.ndarray = field(default_factory=lambda: np.ones(1))
    params: np.ndarray = field(default_factory=lambda: np.zeros(0))
    param_names: list[str] = field(default_factory=list)
    covariance: np.ndarray | None = None
    noise_variance: float = float("nan")
    loss: float = float("nan")
    n_samples: int = 0
    axis: str | None = None
    continuous: ContinuousModel | None = None
    fit_est: float | None = None
    fit_sim: float | None = None
    fit_pred: float | None = None
    k_pred: int | None = None
    fit_initial: str | None = None
    converged: bool | None = None
    unstable: bool = False
    diverges: bool = False
    fit_window: float | None = None

    def __post_init__(self) -> None:
        for name in "abcdf":
            setattr(self, name, np.atleast_1d(np.asarray(getattr(self, name), dtype=float)))
        self.params = np.asarray(self.params, dtype=float)
        if self.covariance is not None:
            self.covariance = np.asarray(self.covariance, dtype=float)

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of ``params`` (square roots of the covariance diagonal)."""
        if self.covariance is None:
            return np.full(self.params.shape, np.nan)
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def n_params(self) -> int:
        return int(self.params.size)

    @property
    def name(self) -> str:
        """A short label such as ``arx(2,2,1)`` or ``process(P2D)``."""
        # the registry imports the estimators, which import this module
        from hexagcs.ident.structures import get

        return get(self.structure).label(self.orders)

    @property
    def nk(self) -> int:
        """Input delay in samples: the number of leading zeros of ``b``."""
        nz = np.flatnonzero(self.b)
        return int(nz[0]) if nz.size else 0

    @property
    def g_den(self) -> np.ndarray:
        """Denominator of the input–output part G = B/(A·F)."""
        return np.convolve(self.a, self.f)

    @property
    def h_num(self) -> np.ndarray:
        """Numerator of the noise model H = C/(A·D)."""
        return self.c

    @property
    def h_den(self) -> np.ndarray:
        """Denominator of the noise model H = C/(A·D)."""
        return np.convolve(self.a, self.d)

    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """Discrete response G(e^{jωTs}) at angular frequencies ``w`` (rad/s)."""
        zinv = np.exp(-1j * np.asarray(w, dtype=float) * self.Ts)
        return _polyval_zinv(self.b, zinv) / _polyval_zinv(self.g_den, zinv)

    def poles(self) -> np.ndarray:
        """Poles of G in the z-plane (roots of A·F)."""
        return np.roots(self.g_den)

    def zeros(self) -> np.ndarray:
        """Zeros of G in the z-plane (roots of B without its leading zeros)."""
        return np.roots(np.trim_zeros(self.b, "f")) if np.any(self.b) else np.zeros(0)


def _polyval_zinv(p: np.ndarray, zinv: np.ndarray) -> np.ndarray:
    # p[0] + p[1] z^-1 + ...: Horner in z^-1 is polyval of the reversed coefficients
    return np.polyval(p[::-1], zinv)
