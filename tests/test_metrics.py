"""Metrics against independent references: similaritymeasures and plain-Python DPs."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import similaritymeasures

from esl_mjx.data import metrics
from esl_mjx.errors import InvalidCurveError

RTOL = 1e-5


def _python_frechet(a, b):
    n, m = len(a), len(b)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = math.dist(a[i], b[j])
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[i][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][j], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i][j - 1], ca[i - 1][j - 1]), d)
    return ca[-1][-1]


def _python_dtw(a, b):
    n, m = len(a), len(b)
    inf = float("inf")
    D = [[inf] * (m + 1) for _ in range(n + 1)]
    D[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            D[i][j] = math.dist(a[i - 1], b[j - 1]) + min(D[i - 1][j], D[i][j - 1], D[i - 1][j - 1])
    return D[n][m]


def _random_pairs():
    rng = np.random.default_rng(0)
    pairs = [(rng.normal(size=(n, 2)) * 10, rng.normal(size=(m, 2)) * 10) for n, m in [(30, 30), (17, 41), (50, 8)]]
    pairs.append((rng.normal(size=(1, 2)), rng.normal(size=(25, 2))))  # one-point curve
    pairs.append((rng.normal(size=(12, 2)), rng.normal(size=(1, 2))))
    rep = np.repeat(rng.normal(size=(5, 2)), 4, axis=0)  # repeated points
    pairs.append((rep, rng.normal(size=(9, 2))))
    pairs.append((rng.normal(size=(20, 3)), rng.normal(size=(15, 3))))  # 3-D
    return pairs


@pytest.mark.parametrize("a,b", _random_pairs())
def test_frechet_matches_oracles(a, b):
    ours = float(metrics.frechet(a, b))
    np.testing.assert_allclose(ours, similaritymeasures.frechet_dist(a, b), rtol=RTOL)
    np.testing.assert_allclose(ours, _python_frechet(a, b), rtol=RTOL)


@pytest.mark.parametrize("a,b", _random_pairs())
def test_the_fast_frechet_reference_is_similaritymeasures(a, b):
    """tests/frechet_reference.py (row-wise clamp scans) equals the cell-by-cell table to rounding."""
    from frechet_reference import frechet_reference

    np.testing.assert_allclose(frechet_reference(a, b), similaritymeasures.frechet_dist(a, b), rtol=1e-12)


@pytest.mark.parametrize("a,b", _random_pairs())
def test_dtw_matches_oracles(a, b):
    ours = float(metrics.dtw(a, b))
    np.testing.assert_allclose(ours, similaritymeasures.dtw(a, b)[0], rtol=RTOL)
    np.testing.assert_allclose(ours, _python_dtw(a, b), rtol=RTOL)


def test_identical_curves_are_zero_and_symmetric():
    a = np.random.default_rng(1).normal(size=(40, 2))
    b = np.random.default_rng(2).normal(size=(33, 2))
    assert float(metrics.frechet(a, a)) == 0.0
    assert float(metrics.dtw(a, a)) == 0.0
    np.testing.assert_allclose(metrics.frechet(a, b), metrics.frechet(b, a), rtol=RTOL)
    np.testing.assert_allclose(metrics.dtw(a, b), metrics.dtw(b, a), rtol=RTOL)


def test_vmap_and_jit_over_batches_match_loop():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(6, 40, 2)), rng.normal(size=(6, 35, 2))
    f = jax.jit(jax.vmap(metrics.frechet))
    g = jax.jit(jax.vmap(metrics.dtw))
    np.testing.assert_allclose(f(A, B), [similaritymeasures.frechet_dist(a, b) for a, b in zip(A, B)], rtol=RTOL)
    np.testing.assert_allclose(g(A, B), [similaritymeasures.dtw(a, b)[0] for a, b in zip(A, B)], rtol=RTOL)


def test_dtw_velocity_is_dtw_of_differences():
    rng = np.random.default_rng(4)
    a, b, dt = rng.normal(size=(30, 2)), rng.normal(size=(26, 2)), 0.01
    expected = _python_dtw(np.diff(a, axis=0) / dt, np.diff(b, axis=0) / dt)
    np.testing.assert_allclose(metrics.dtw_velocity(a, b, dt), expected, rtol=RTOL)


def test_mean_squared_jerk_matches_formula_and_polynomials():
    rng = np.random.default_rng(5)
    x, dt = rng.normal(size=(50, 2)), 0.02
    j = np.array([(x[i + 3] - 3 * x[i + 2] + 3 * x[i + 1] - x[i]) / dt**3 for i in range(len(x) - 3)])
    np.testing.assert_allclose(metrics.mean_squared_jerk(x, dt), np.mean(np.sum(j**2, axis=1)), rtol=RTOL)
    t = np.arange(100) * dt
    quadratic = np.stack([t**2, 3 * t**2 - t], axis=1)  # third derivative zero
    # float32 cancellation leaves ~1e-2 of the 1/dt³ = 1.25e5 amplification; a wrong stencil gives >> 1.
    np.testing.assert_allclose(metrics.mean_squared_jerk(quadratic, dt), 0.0, atol=0.05)
    cubic = np.stack([t**3, np.zeros_like(t)], axis=1)  # jerk 6 everywhere
    np.testing.assert_allclose(metrics.mean_squared_jerk(cubic, dt), 36.0, rtol=1e-3)


def test_frechet_gradient_is_finite_at_coincident_points():
    a = jnp.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    g = jax.grad(lambda x: metrics.frechet(x, a + jnp.array([0.0, 0.5])))(a)
    assert np.all(np.isfinite(g))
    g0 = jax.grad(lambda x: metrics.dtw(x, a))(a)
    assert np.all(np.isfinite(g0))


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((0, 2)), "at least 1 point"),
        (np.zeros((5,)), "must be \\(points, dims\\)"),
        (np.zeros((3, 2, 1)), "must be \\(points, dims\\)"),
        (np.array([[0.0, 1.0], [np.nan, 2.0]]), "non-finite value nan at index \\(1, 0\\)"),
        (np.array([[0.0, np.inf]]), "non-finite value inf"),
    ],
)
def test_bad_curves_raise_typed_errors(bad, match):
    good = np.zeros((4, 2))
    with pytest.raises(InvalidCurveError, match=match):
        metrics.frechet(bad, good)
    with pytest.raises(InvalidCurveError, match=match):
        metrics.dtw(good, bad)


def test_dimension_mismatch_and_short_jerk_curve():
    with pytest.raises(InvalidCurveError, match="differ in dimension"):
        metrics.frechet(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(InvalidCurveError, match="at least 4 point"):
        metrics.mean_squared_jerk(np.zeros((3, 2)), 0.1)
    with pytest.raises(InvalidCurveError, match="numeric"):
        metrics.frechet(np.array([["a", "b"]]), np.zeros((1, 2)))
