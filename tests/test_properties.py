"""Property-based tests (hypothesis) on adversarial arrays: metrics, windows, board mapping, aliases.

Shapes are fixed per test so every jitted function compiles once; ``max_examples`` is modest.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from esl_mjx.data import lasa, metrics
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import UnknownShapeError
from esl_mjx.data.windows import denormalise, fit_normaliser, make_windows, normalise

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
coord = st.floats(-50, 50, allow_nan=False, allow_infinity=False, width=32)
curve = hnp.arrays(np.float32, (6, 2), elements=coord)
curve5 = hnp.arrays(np.float32, (5, 2), elements=coord)
frechet = jax.jit(metrics.frechet)
dtw = jax.jit(metrics.dtw)


def _dists(a, b):
    return np.linalg.norm(a[:, None].astype(np.float64) - b[None].astype(np.float64), axis=-1)


def _frechet_ref(a, b):
    """The textbook O(nm) recursion (Eiter & Mannila), float64."""
    d = _dists(a, b)
    c = np.full_like(d, np.inf)
    for i in range(d.shape[0]):
        for j in range(d.shape[1]):
            prev = 0.0 if i == j == 0 else min(c[i - 1, j] if i else np.inf, c[i, j - 1] if j else np.inf,
                                               c[i - 1, j - 1] if i and j else np.inf)
            c[i, j] = max(prev, d[i, j])
    return c[-1, -1]


@SETTINGS
@given(curve, curve5)
def test_frechet_properties(a, b):
    f_ab, f_ba = float(frechet(a, b)), float(frechet(b, a))
    d = _dists(a, b)
    tol = 1e-4 * (1 + d.max())
    assert abs(f_ab - f_ba) <= tol  # symmetric
    assert f_ab >= 0
    assert f_ab <= d.max() + tol  # never more than the largest pairwise distance
    assert f_ab >= max(d[0, 0], d[-1, -1]) - tol  # both curves' endpoints are coupled
    assert abs(f_ab - _frechet_ref(a, b)) <= tol
    assert float(dtw(a, b)) >= f_ab - tol  # the path's sum >= its largest term


@SETTINGS
@given(curve)
def test_frechet_and_dtw_vanish_on_identical_curves(a):
    assert float(frechet(a, a)) == 0.0
    assert float(dtw(a, a)) == 0.0


@SETTINGS
@given(curve, curve, curve)
def test_frechet_triangle_inequality(a, b, c):
    ab, bc, ac = (float(frechet(x, y)) for x, y in ((a, b), (b, c), (a, c)))
    assert ac <= ab + bc + 1e-4 * (1 + ab + bc)


@SETTINGS
@given(hnp.arrays(np.float64, (2, 7, 2), elements=st.floats(-1e4, 1e4, allow_nan=False)))
def test_normalise_round_trip(pos):
    assume(np.ptp(pos.reshape(-1, 2), axis=0).max() > 1e-2)
    norm = fit_normaliser(pos)
    x = jnp.asarray(pos, jnp.float32)
    z = normalise(x, norm)
    assert float(jnp.abs(z).max()) <= 1 + 1e-5  # onto [-1, 1], aspect kept
    np.testing.assert_allclose(denormalise(z, norm), x, rtol=1e-5, atol=1e-6 * (1 + np.abs(pos).max()))


@SETTINGS
@given(st.integers(2, 6), st.integers(1, 6), st.integers(1, 8), st.integers(6, 20))
def test_windows_equal_slicing(window, stride, n_windows, t):
    assume(stride <= window and t >= window)
    pos = np.stack([np.arange(t, dtype=np.float32), -np.arange(t, dtype=np.float32)], -1)[None]  # (1, t, 2)
    w = make_windows(pos, window, stride=stride, n_windows=n_windows)
    padded = np.concatenate([pos, np.repeat(pos[:, -1:], max(0, (n_windows - 1) * stride + window - t), 1)], 1)
    assert w.inputs.shape == (1, n_windows, 2) and w.targets.shape == (1, n_windows, window - 1, 2)
    for i in range(n_windows):
        np.testing.assert_array_equal(w.inputs[0, i], padded[0, i * stride])
        np.testing.assert_array_equal(w.targets[0, i], padded[0, i * stride + 1: i * stride + window])


@SETTINGS
@given(st.integers(1, 3), st.integers(5, 40))
def test_paper_windows_are_non_overlapping_blocks(d, t):
    pos = np.random.default_rng(t).normal(size=(d, t, 2)).astype(np.float32)
    w = make_windows(pos, 5)
    n = t // 5
    np.testing.assert_array_equal(w.inputs, pos[:, 0: n * 5: 5])
    np.testing.assert_array_equal(w.targets.reshape(d, n * 4, 2),
                                  pos[:, : n * 5].reshape(d, n, 5, 2)[:, :, 1:].reshape(d, n * 4, 2))


@pytest.mark.parametrize("bad", [np.full((1, 6, 2), np.nan), np.full((1, 6, 2), np.inf), np.zeros((6, 2)),
                                 np.zeros((1, 3, 2))])
def test_windows_refuse_adversarial_demos(bad):
    from esl_mjx.errors import InvalidCurveError

    with pytest.raises(InvalidCurveError):
        make_windows(bad, 4)


_MAP = BoardMapping()
_lx, _ly = _MAP.lasa_x_range, _MAP.lasa_y_range


@SETTINGS
@given(hnp.arrays(np.float64, (8, 2), elements=st.floats(0, 1)))
def test_board_to_lasa_inverts_to_board(u):
    p = np.stack([_lx[0] + u[:, 0] * (_lx[1] - _lx[0]), _ly[0] + u[:, 1] * (_ly[1] - _ly[0])], -1)
    b = _MAP.to_board(jnp.asarray(p, jnp.float32))
    assert b.shape == (8, 3) and np.allclose(b[:, 2], _MAP.z)
    span = max(_lx[1] - _lx[0], _ly[1] - _ly[0])
    np.testing.assert_allclose(_MAP.to_lasa(b), p, atol=1e-5 * span)
    assert bool(jnp.all(_MAP.contains(jnp.asarray(p, jnp.float32), tol=1e-4 * span)))


def _respell(name: str, flips: list[bool], seps: list[int]) -> str:
    out = []
    for i, ch in enumerate(name):
        out.append(ch.swapcase() if flips[i % len(flips)] else ch)
        if seps[i % len(seps)] == 1:
            out.append("_")
        elif seps[i % len(seps)] == 2:
            out.append("-")
    return "".join(out)


@SETTINGS
@given(st.sampled_from(lasa.SHAPES), st.lists(st.booleans(), min_size=1, max_size=5),
       st.lists(st.sampled_from([0, 0, 0, 1, 2]), min_size=1, max_size=5))
def test_shape_aliases_resolve_any_spelling(name, flips, seps):
    assert lasa.resolve_name(_respell(name, flips, seps)) == name


@SETTINGS
@given(st.text(min_size=0, max_size=12))
def test_unknown_shape_names_are_refused_with_the_name(text):
    try:
        got = lasa.resolve_name(text)
    except UnknownShapeError as e:
        assert repr(text) in str(e)
    else:
        assert got in lasa.SHAPES
