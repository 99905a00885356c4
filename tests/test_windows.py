import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.errors import InvalidCurveError
from esl_mjx.data.windows import denormalise, fit_normaliser, make_windows, normalise


def _loop_windows(pos, r):
    ins, tgs = [], []
    for demo in pos:
        ins.append([demo[i * r] for i in range(len(demo) // r)])
        tgs.append([demo[i * r + 1: i * r + r] for i in range(len(demo) // r)])
    return np.array(ins), np.array(tgs)


def test_windows_match_python_loop_and_paper_indices():
    pos = np.random.default_rng(0).normal(size=(3, 1000, 2)).astype(np.float32)
    w = make_windows(pos, 49)
    ins, tgs = _loop_windows(pos, 49)
    assert w.inputs.shape == (3, 20, 2) and w.targets.shape == (3, 20, 48, 2)
    np.testing.assert_array_equal(w.inputs, ins)
    np.testing.assert_array_equal(w.targets, tgs)
    np.testing.assert_array_equal(w.inputs[:, 19], pos[:, 931])


def test_windows_jit_equal_eager():
    pos = jnp.asarray(np.random.default_rng(1).normal(size=(2, 200, 2)), jnp.float32)
    jw = jax.jit(make_windows, static_argnums=1)(pos, 49)
    np.testing.assert_array_equal(jw.targets, make_windows(pos, 49).targets)


@pytest.mark.parametrize("bad", [np.zeros((10, 2)), np.zeros((1, 10, 2)), np.full((1, 100, 2), np.nan)])
def test_windows_bad_input_raises(bad):
    with pytest.raises(InvalidCurveError):
        make_windows(bad, 49)


def test_normalise_round_trip_and_range():
    pos = np.random.default_rng(2).uniform(-40, 30, size=(7, 100, 2))
    n = fit_normaliser(pos)
    z = normalise(jnp.asarray(pos, jnp.float32), n)
    assert float(jnp.abs(z).max()) == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_allclose(denormalise(z, n), pos, atol=1e-4)
    p32 = jnp.asarray(pos, jnp.float32)
    np.testing.assert_allclose(jax.jit(denormalise)(jax.jit(normalise)(p32, n), n), pos, atol=1e-4)


def test_normaliser_refuses_degenerate():
    with pytest.raises(InvalidCurveError):
        fit_normaliser(np.ones((1, 5, 2)))
