"""Small dense linear algebra for tall, thin problems.

Identification solves many least-squares problems with thousands of rows and a handful of
columns, and exponentiates 2×2 to 5×5 matrices. LAPACK's general routines (SVD, QR, Padé
with scaling) pay fixed costs that dominate on such shapes, and with multithreaded BLAS on a
loaded machine those costs grow to milliseconds per call. These helpers reduce the work to
one Gram matrix product and an n×n eigenproblem, and exponentiate without LAPACK.
"""

from __future__ import annotations

import numpy as np

# Eigenvalues of the (column-scaled) Gram matrix below this fraction of the largest are
# treated as zero: the columns are then linearly dependent to about 1e-6.
_RANK_TOL = 1e-12


def scaled_gram_eig(b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column norms of ``b`` and the eigenpairs of its Gram matrix with unit columns.

    The scaling is applied to the n×n Gram matrix, not to a copy of the N×n ``b``: the same
    numbers at a fraction of the memory traffic, which is what these calls spend their time on.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        g = b.T @ b
    pre = None
    if not np.all(np.isfinite(g)):
        # columns so large that their squares overflow (an unstable model's simulation):
        # bring a copy to unit peak first
        pre = np.max(np.abs(b), axis=0)
        pre[(pre == 0) | ~np.isfinite(pre)] = 1.0
        g = (b / pre).T @ (b / pre)
    norms = np.sqrt(np.diag(g)).copy()
    norms[norms == 0] = 1.0
    w, v = np.linalg.eigh(g / np.outer(norms, norms))
    return (norms if pre is None else norms * pre), w, v


def orthonormal_basis(b: np.ndarray) -> np.ndarray:
    """Columns spanning the same space as ``b`` (N×n), orthonormal; dependent ones dropped."""
    if b.shape[1] == 0:
        return b
    norms, w, v = scaled_gram_eig(b)
    keep = w > _RANK_TOL * max(w.max(), 0.0)
    return b @ (v[:, keep] / np.sqrt(w[keep]) / norms[:, None])


def project_out(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x minus its projection onto the orthonormal columns ``q`` (x a vector or N×m)."""
    if q.shape[1] == 0:
        return x
    return x - q @ (q.T @ x)


def lstsq_tall(b: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares coefficients of y ≈ b·c and the residual y − b·c (minimum-norm c)."""
    if b.shape[1] == 0:
        return np.zeros(0), y
    norms, w, v = scaled_gram_eig(b)
    keep = w > _RANK_TOL * max(w.max(), 0.0)
    vk = v[:, keep]
    d = norms.reshape((-1,) + (1,) * (np.ndim(y) - 1))  # also for y with several columns
    wk = w[keep].reshape((-1,) + (1,) * (np.ndim(y) - 1))
    c = (vk @ ((vk.T @ ((b.T @ y) / d)) / wk)) / d
    return c, y - b @ c


def vdot(x: np.ndarray, y: np.ndarray) -> float:
    """Σ x·y of two long vectors without BLAS (its threaded ``ddot`` stalls on busy cores)."""
    return float(np.sum(x * y))


def expm_small(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix by scaling and squaring a Taylor series.

    The matrix is scaled to 1-norm ≤ 0.5, where 13 terms of the series are exact to about
    2e-14 relative, then squared back.
    """
    n = m.shape[0]
    norm = float(np.max(np.sum(np.abs(m), axis=0))) if n else 0.0
    s = int(np.ceil(np.log2(norm / 0.5))) if norm > 0.5 else 0
    a = m / 2.0**s
    eye = np.eye(n)
    e = eye
    for k in range(13, 0, -1):
        e = eye + (a @ e) / k
    for _ in range(s):
        e = e @ e
    return e
