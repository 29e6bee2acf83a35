"""ARX models by linear least squares.

The model is A(q)y(t) = B(q)u(t) + e(t) with
A = 1 + a1 q⁻¹ + … + a_na q⁻ⁿᵃ and B = b1 q⁻ⁿᵏ + … + b_nb q^-(nk+nb-1), the structure of
(5.2), (5.4), (5.6) and (5.8). It is linear in the parameters, so y(t) = φ(t)ᵀθ + e(t)
is solved by QR in one pass.
"""

from __future__ import annotations

import numpy as np

from hexagcs.ident.errors import IdentError
from hexagcs.ident.linalg import vdot
from hexagcs.ident.model import Model


def check_orders(**orders: int) -> None:
    """Raise IdentError unless every order is a non-negative integer."""
    for key, val in orders.items():
        if int(val) != val or val < 0:
            raise IdentError(f"order {key} must be a non-negative integer, got {val!r}")


def regressors(
    y: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """Regression matrix Φ and target vector of the ARX predictor.

    Row t holds φ(t) = [-y(t-1) … -y(t-na), u(t-nk) … u(t-nk-nb+1)]. The first
    n0 = max(na, nk+nb-1) samples only serve as past values, so no initial condition has to
    be assumed.

    Returns
    -------
    phi, target, n0
        Φ of shape (N-n0, na+nb), y(n0:), and n0.
    """
    n = y.size
    n0 = max(na, nk + nb - 1, 0)
    if n - n0 <= na + nb:
        raise IdentError(f"too little data for arx({na},{nb},{nk}): {n} samples")
    m = n - n0
    phi = np.empty((m, na + nb))
    for i in range(1, na + 1):
        phi[:, i - 1] = -y[n0 - i : n - i]
    for j in range(nb):
        lag = nk + j
        phi[:, na + j] = u[n0 - lag : n - lag]
    return phi, y[n0:], n0


def arx(
    u: np.ndarray,
    y: np.ndarray,
    Ts: float,
    na: int,
    nb: int,
    nk: int = 1,
    *,
    axis: str | None = None,
) -> Model:
    """Estimate an ARX(na, nb, nk) model by least squares.

    Parameters
    ----------
    u, y
        Input and output, one-dimensional and of equal length (detrended).
    Ts
        Sample time in seconds.
    na, nb, nk
        MATLAB's orders: poles, numerator coefficients, input delay in samples.

    Returns
    -------
    Model
        With ``a = [1, a1, …]``, ``b = [0]*nk + [b1, …]``, covariance λ(ΦᵀΦ)⁻¹ where
        λ = ‖ε‖²/(N−d) with N regression rows and d = na+nb parameters.
    """
    check_orders(na=na, nb=nb, nk=nk)
    if na + nb == 0:
        raise IdentError("arx needs na + nb > 0")
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    phi, target, _ = regressors(y, u, na, nb, nk)
    q, r = np.linalg.qr(phi)
    # An ill-conditioned R means the input does not excite all parameters: say so rather than
    # return numbers that mean nothing.
    diag = np.abs(np.diag(r))
    if diag.min() <= 1e-13 * diag.max():
        raise IdentError(f"arx({na},{nb},{nk}): regressors are linearly dependent (no excitation?)")
    theta = np.linalg.solve(r, q.T @ target)
    eps = target - phi @ theta
    m, d = phi.shape
    sse = vdot(eps, eps)
    lam = sse / max(m - d, 1)
    rinv = np.linalg.solve(r, np.eye(d))
    cov = lam * (rinv @ rinv.T)
    a = np.concatenate(([1.0], theta[:na]))
    b = np.concatenate((np.zeros(nk), theta[na:]))
    names = [f"a{i}" for i in range(1, na + 1)] + [f"b{j}" for j in range(1, nb + 1)]
    return Model(
        structure="arx", orders={"na": na, "nb": nb, "nk": nk}, Ts=float(Ts), a=a, b=b,
        params=theta, param_names=names, covariance=cov, noise_variance=lam, loss=sse / m,
        n_samples=m, axis=axis,
    )  # fmt: skip
