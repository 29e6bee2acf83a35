"""The tall least-squares helpers against numpy's SVD-based solvers."""

import numpy as np
import pytest

from hexagcs.ident.linalg import lstsq_tall, orthonormal_basis, project_out


def _tall(seed=0, n=2000, k=4):
    rng = np.random.default_rng(seed)
    # columns of very different scales, as regressors of rates and virtual controls are
    return rng.standard_normal((n, k)) * np.array([1e-3, 1.0, 50.0, 1e3])[:k]


def test_lstsq_tall_matches_numpy():
    b = _tall()
    y = b @ np.array([2.0, -1.0, 0.5, 1e-3]) + np.random.default_rng(1).standard_normal(2000)
    c, r = lstsq_tall(b, y)
    ref = np.linalg.lstsq(b, y, rcond=None)[0]
    np.testing.assert_allclose(c, ref, rtol=1e-8)
    np.testing.assert_allclose(r, y - b @ ref, rtol=1e-8, atol=1e-10)


def test_lstsq_tall_several_right_hand_sides():
    b = _tall(2)
    y = np.random.default_rng(3).standard_normal((2000, 3))
    c, r = lstsq_tall(b, y)
    np.testing.assert_allclose(c, np.linalg.lstsq(b, y, rcond=None)[0], rtol=1e-8)
    assert r.shape == y.shape


def test_dependent_columns_give_the_minimum_norm_solution():
    b = _tall(4, k=2)
    b = np.column_stack((b, b[:, 1]))  # third column repeats the second
    y = b[:, 1] * 3.0
    c, r = lstsq_tall(b, y)
    assert c[1] == pytest.approx(1.5) and c[2] == pytest.approx(1.5)
    assert np.max(np.abs(r)) < 1e-9 * np.max(np.abs(y))


def test_orthonormal_basis_spans_the_columns():
    b = _tall(5)
    q = orthonormal_basis(b)
    np.testing.assert_allclose(q.T @ q, np.eye(4), atol=1e-9)
    assert np.max(np.abs(project_out(q, b))) < 1e-9 * np.max(np.abs(b))


def test_columns_whose_squares_overflow():
    # The simulation of an unstable candidate model grows past 1e154: its square overflows.
    b = _tall(6, k=2)
    b[:, 1] *= 1e160
    y = 2.0 * b[:, 0]
    c, r = lstsq_tall(b, y)
    assert c[0] == pytest.approx(2.0) and abs(c[1]) < 1e-150
    assert np.max(np.abs(r)) < 1e-9 * np.max(np.abs(y))
