
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.models import reservoir as R
from esl_mjx.errors import InvalidConfigError


@pytest.mark.parametrize("topology", ["bernoulli", "fixed"])
def test_spectral_radius_matches_numpy_eigvals(topology):
    res = R.build_reservoir(3, n=300, p=0.05, spectral_radius=0.7, topology=topology)
    dense = np.asarray(R.ell_to_dense(res.w), np.float64)
    assert np.abs(np.linalg.eigvals(dense)).max() == pytest.approx(0.7, rel=1e-4)


def test_arnoldi_radius_vs_dense():
    m = R.sample_matrix(np.random.default_rng(0), 200, 0.05)
    assert R.estimate_spectral_radius(m) == pytest.approx(np.abs(np.linalg.eigvals(m.toarray())).max(), rel=1e-6)


def test_same_seed_same_matrix_other_seed_differs():
    a, b, c = (R.build_reservoir(s, n=400, p=0.02) for s in (5, 5, 6))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.w.values, c.w.values)


def test_density_and_weight_range():
    m = R.sample_matrix(np.random.default_rng(1), 1000, 0.01, (-0.5, 0.5))
    assert m.nnz / 1e6 == pytest.approx(0.01, rel=0.05)
    assert m.data.min() >= -0.5 and m.data.max() <= 0.5
    res = R.build_reservoir(1, n=500, p=0.02, input_scale=0.3)
    assert float(jnp.abs(res.w_in).max()) <= 0.3 and float(jnp.abs(res.w_in).max()) > 0.25


@pytest.mark.parametrize("shape", [(200,), (1, 200), (3, 200), (2, 3, 200)])
def test_ell_matvec_and_grad_vs_dense(shape):
    res = R.build_reservoir(2, n=200, p=0.05, spectral_radius=0.9)
    dense = R.ell_to_dense(res.w)
    x = jax.random.normal(jax.random.key(0), shape)
    np.testing.assert_allclose(R.ell_matvec(x, res.w), x @ dense.T, atol=1e-5)
    g = jax.grad(lambda x: jnp.sum(jnp.sin(R.ell_matvec(x, res.w))))(x)
    np.testing.assert_allclose(g, jnp.cos(x @ dense.T) @ dense, atol=1e-5)


def test_leaky_step_reference():
    res = R.build_reservoir(2, n=100, p=0.1, leak=0.3)
    x, drive = jnp.full(100, 0.1), jnp.linspace(-1, 1, 100)
    ref = 0.7 * x + 0.3 * np.tanh(drive + np.asarray(R.ell_to_dense(res.w)) @ np.asarray(x))
    np.testing.assert_allclose(R.leaky_step(res, x, drive), ref, atol=1e-6)


@pytest.mark.parametrize("kw", [dict(leak=0.0), dict(leak=1.5), dict(spectral_radius=0.0), dict(p=0.0),
                                dict(p=1.2), dict(n=1), dict(input_scale=-1.0)])
def test_bad_hyperparameters_raise(kw):
    args = dict(n=50, p=0.1) | kw
    with pytest.raises(InvalidConfigError):
        R.build_reservoir(0, **args)


def test_large_radius_warns():
    with pytest.warns(R.EchoStatePropertyWarning):
        R.build_reservoir(0, n=50, p=0.1, spectral_radius=1.5)


def test_a_common_ell_width_pads_the_same_matrix():
    """Seeds' own widths differ (each seed's programs compile again); padded to one width they are the
    same matrices, the same product and gradient, and share shapes."""
    own = [R.build_reservoir(s, 400, 0.05) for s in (0, 1, 2)]
    widths = [R.ell_width(s, 400, 0.05) for s in (0, 1, 2)]
    assert widths == [max(r.w.indices.shape[1], r.w.t_indices.shape[1]) for r in own]
    assert len(set(widths)) > 1  # else the padding below would check nothing
    k = max(widths)
    x = jax.random.normal(jax.random.key(0), (3, 400))
    f = lambda x, w: jnp.sum(jnp.sin(R.ell_matvec(x, w)))
    for s, r in enumerate(own):
        p = R.build_reservoir(s, 400, 0.05, min_width=k)
        assert p.w.indices.shape == p.w.t_indices.shape == (400, k)
        np.testing.assert_array_equal(R.ell_to_dense(p.w), R.ell_to_dense(r.w))
        np.testing.assert_allclose(R.ell_matvec(x, p.w), R.ell_matvec(x, r.w), atol=1e-6)
        np.testing.assert_allclose(jax.grad(f)(x, p.w), jax.grad(f)(x, r.w), atol=1e-6)


@pytest.mark.parametrize("bad", [-1, 2.5, True])
def test_bad_ell_width_is_a_typed_error_naming_it(bad):
    from esl_mjx.learn.config import ReservoirConfig

    with pytest.raises(InvalidConfigError, match="ell_width"):
        ReservoirConfig(ell_width=bad)
