"""Soft-DTW (esl_mjx.learn.soft_dtw) against a Python double loop of the recursion, hard DTW as γ → 0,
its gradient against central differences; the inner-fold loss scored by it against a loop of NumPy
fits, stepped cells and the loop recursion."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import BpttConfig, RunConfig
from esl_mjx.learn.inner_folds import inner_fold_loss
from esl_mjx.learn.soft_dtw import soft_dtw, soft_dtw_divergence


def loop_soft_dtw(x, y, gamma=None):
    """R_nm by the textbook double loop in Python floats; gamma None: hard DTW (a plain min)."""
    n, m = len(x), len(y)
    r = [[math.inf] * (m + 1) for _ in range(n + 1)]
    r[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            a = (r[i - 1][j - 1], r[i - 1][j], r[i][j - 1])
            lo = min(a)
            soft = lo if gamma is None else lo - gamma * math.log(sum(math.exp(-(v - lo) / gamma) for v in a))
            r[i][j] = float(np.sum((np.asarray(x[i - 1], float) - np.asarray(y[j - 1], float)) ** 2)) + soft
    return r[n][m]


def test_matches_the_loop_recursion_for_unequal_lengths_and_every_gamma():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(9, 2)), rng.normal(size=(14, 2))
    for gamma in (1e-3, 0.1, 1.0, 10.0):
        want = loop_soft_dtw(x, y, gamma)
        assert float(soft_dtw(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), gamma)) == pytest.approx(want, rel=1e-5)
    assert loop_soft_dtw(x, y, 10.0) < loop_soft_dtw(x, y) - 1.0  # γ matters: smoothing lowers the minimum


def test_small_gamma_is_hard_dtw_and_forgives_timing():
    t = np.linspace(0, 1, 40)
    x = np.c_[np.cos(3 * t), np.sin(2 * t)]
    y = np.c_[np.cos(3 * t ** 1.5), np.sin(2 * t ** 1.5)]  # the same path, drawn at another pace
    got = float(soft_dtw(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), 1e-5))
    assert got == pytest.approx(loop_soft_dtw(x, y), abs=1e-3)
    div = float(soft_dtw_divergence(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), 1e-4))
    assert 0 <= div < 0.05 * np.sum((x - y) ** 2)  # the time-aligned error charges the pace; soft-DTW barely


def test_divergence_is_zero_on_the_diagonal_and_positive_off_it():
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(12, 2)), jnp.float32)
    assert float(soft_dtw_divergence(x, x, 0.1)) == pytest.approx(0.0, abs=1e-6)
    for s in range(3):
        y = jnp.asarray(rng.normal(size=(10 + s, 2)), jnp.float32)
        assert float(soft_dtw_divergence(x, y, 0.1)) > 0.1


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(2)
    x, y = (jnp.asarray(rng.normal(size=s), jnp.float32) for s in ((8, 2), (11, 2)))
    f = lambda a: soft_dtw_divergence(a, y, 0.3)  # noqa: E731
    g = jax.grad(f)(x)
    v = jnp.asarray(rng.normal(size=x.shape), jnp.float32)
    eps = 1e-2
    numeric = float(f(x + eps * v) - f(x - eps * v)) / (2 * eps)
    assert abs(numeric) > 0.1
    assert float(jnp.vdot(g, v)) == pytest.approx(numeric, rel=1e-2)


def test_inner_fold_loss_scored_by_soft_dtw_matches_a_loop():
    from tests.test_inner_folds import _loop_drawings, _setup
    graphdef, trainable, fixed, win = _setup()
    gamma = 0.01
    got = float(inner_fold_loss(trainable, fixed, graphdef, win.inputs, win.targets, jax.random.key(0),
                                lam=0.1, noise=0.0, copies=0, loss="soft_dtw", gamma=gamma))
    terms = []
    for drawn, demo in zip(_loop_drawings(graphdef, trainable, fixed, win, 0.1), np.asarray(win.targets, np.float64)):
        p, q = drawn.reshape(-1, 2), demo.reshape(-1, 2)
        div = loop_soft_dtw(p, q, gamma) - 0.5 * (loop_soft_dtw(p, p, gamma) + loop_soft_dtw(q, q, gamma))
        terms.append(div / len(p))
    assert np.mean(terms) > 1e-3  # the drawings are off their demos
    assert got == pytest.approx(float(np.mean(terms)), rel=5e-3)


def test_inner_loss_is_validated():
    from tests.test_inner_folds import _setup
    graphdef, trainable, fixed, win = _setup()
    with pytest.raises(InvalidConfigError, match="loss='dtw'"):
        inner_fold_loss(trainable, fixed, graphdef, win.inputs, win.targets, jax.random.key(0), 0.1, 0.0, loss="dtw")
    with pytest.raises(InvalidConfigError, match="inner_loss='dtw'"):
        RunConfig(bptt=BpttConfig(inner_loss="dtw"))
    with pytest.raises(InvalidConfigError, match="inner_loss"):  # the loss of inner folds only
        RunConfig(model="esl", bptt=BpttConfig(inner_loss="soft_dtw"))
    with pytest.raises(InvalidConfigError, match="soft_dtw_gamma"):
        RunConfig(bptt=BpttConfig(soft_dtw_gamma=0.0))
