"""Every λ of a ridge grid from one factorisation, against one fit per λ.

References: :func:`~esl_mjx.models.esn.spectral_ridge` (one eigendecomposition) against the direct
solve ``np.linalg.solve(G + λ I, R)``, a badly conditioned Gram matrix included.
"""

import numpy as np
import pytest

from esl_mjx.models.esn import spectral_ridge

LAMS = (1e-8, 1e-4, 1e-2, 1.0, 100.0)


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("rows,cols", [(40, 12), (12, 40)])  # primal XᵀX and dual XXᵀ shapes of a Gram matrix
def test_spectral_ridge_is_the_direct_solve_at_every_lambda(rows, cols):
    rng = np.random.default_rng(0)
    x, r = rng.normal(size=(rows, cols)), rng.normal(size=(min(rows, cols), 3))
    g = x.T @ x if rows > cols else x @ x.T
    w = spectral_ridge(g, r, LAMS)
    assert w.shape == (len(LAMS), *r.shape) and w.dtype == np.float64
    for lam, wl in zip(LAMS, w):
        assert _rel(wl, np.linalg.solve(g + lam * np.eye(len(g)), r)) < 1e-9, lam


def test_spectral_ridge_on_a_badly_conditioned_gram_matrix():
    # singular values 1 .. 1e-7 (the Gram's eigenvalues 1 .. 1e-14) and a rank-deficient direction:
    # cond(G + λ I) is ~1/λ, up to 1e8 at λ = 1e-8, where both solves lose ~8 digits
    rng = np.random.default_rng(1)
    u, _ = np.linalg.qr(rng.normal(size=(60, 30)))
    v, _ = np.linalg.qr(rng.normal(size=(30, 30)))
    s = np.concatenate([np.logspace(0, -7, 29), [0.0]])
    x = (u * s) @ v.T
    g, r = x.T @ x, x.T @ rng.normal(size=(60, 4))
    assert np.linalg.cond(g) > 1e14
    for lam, wl in zip(LAMS, spectral_ridge(g, r, LAMS)):
        assert _rel(wl, np.linalg.solve(g + lam * np.eye(30), r)) < 1e-5, lam


def test_spectral_ridge_of_float32_inputs_is_the_float64_solve():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 20)).astype(np.float32)
    g, r = x.T @ x, rng.normal(size=(20, 2)).astype(np.float32)
    g64, r64 = g.astype(np.float64), r.astype(np.float64)
    for lam, wl in zip(LAMS[1:], spectral_ridge(g, r, LAMS[1:])):
        assert wl.dtype == np.float64
        assert _rel(wl, np.linalg.solve(g64 + lam * np.eye(20), r64)) < 1e-10
        assert _rel(wl.astype(np.float32), np.linalg.solve(g + np.float32(lam) * np.eye(20, dtype=np.float32), r)) < 1e-5
