"""Host (SciPy) matvec vs the JAX gather, the teacher-forced fast loss, windows options, ridge path, grid."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from esl_mjx import reservoir as R
from esl_mjx.errors import InvalidConfigError, InvalidCurveError
from esl_mjx.esn import ridge
from esl_mjx.policy import init_policy
from esl_mjx.run_config import RunConfig
from esl_mjx.training import loss_fn, teacher_forced_outputs
from esl_mjx.windows import Normaliser, make_windows


@pytest.fixture
def gather_then_host():
    old = R.set_matvec_backend("gather")
    yield
    R.set_matvec_backend(old)


@pytest.mark.parametrize("topology", ["bernoulli", "fixed"])
def test_host_matvec_equals_gather_with_grad_and_vmap(topology, gather_then_host):
    res = R.build_reservoir(3, n=300, p=0.05, topology=topology)
    x = jax.random.normal(jax.random.key(0), (4, 3, 300))
    w2 = jax.tree.map(lambda a: jnp.stack([a, a]), res.w)
    f = lambda x, w: jnp.sum(jnp.sin(R.ell_matvec(x, w)))
    outs = {}
    for b in ("gather", "host"):
        R.set_matvec_backend(b)
        outs[b] = (jax.jit(R.ell_matvec)(x, res.w), jax.jit(jax.grad(f))(x, res.w),
                   jax.vmap(R.ell_matvec, in_axes=(0, None))(x, res.w),
                   jax.vmap(R.ell_matvec, in_axes=(None, 0))(x, w2), jax.vmap(R.ell_matvec)(x[:2], w2))
    dense = np.asarray(R.ell_to_dense(res.w))
    np.testing.assert_allclose(outs["host"][0], np.asarray(x) @ dense.T, atol=1e-5)
    for a, b in zip(outs["gather"], outs["host"]):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, atol=1e-5)


def test_host_matvec_unregistered_matrix_errors(gather_then_host):
    res = R.build_reservoir(4, n=100, p=0.05)
    other = res.w._replace(values=res.w.values * 1.5, t_values=res.w.t_values * 1.5)
    R.set_matvec_backend("host")
    with pytest.raises(Exception, match="not registered"):
        jax.block_until_ready(R.ell_matvec(jnp.ones(100), other))
    R.register_host(other)
    np.testing.assert_allclose(R.ell_matvec(jnp.ones(100), other), 1.5 * R.ell_matvec(jnp.ones(100), res.w), rtol=1e-5)
    with pytest.raises(InvalidConfigError):
        R.set_matvec_backend("cuda")


def test_auto_backend_uses_gather_for_a_single_state(gather_then_host):
    # "auto" on the CPU: SciPy through pure_callback for a batch, the JAX gather for one state
    # (batch 1), where the callback's per-call cost dominates; both compute the same product.
    res = R.build_reservoir(5, n=200, p=0.05)
    R.set_matvec_backend("auto")
    one = jax.make_jaxpr(R.ell_matvec)(jnp.ones((1, 200)), res.w)
    many = jax.make_jaxpr(R.ell_matvec)(jnp.ones((7, 200)), res.w)
    assert "pure_callback" not in str(one) and "gather" in str(one)
    if jax.default_backend() == "cpu":
        assert "pure_callback" in str(many)
    x = jax.random.normal(jax.random.key(1), (7, 200))
    np.testing.assert_allclose(R.ell_matvec(x[:1], res.w), R.ell_matvec(x, res.w)[:1], atol=1e-5)


@pytest.mark.parametrize("model", ["esl", "ff", "esn"])
def test_fast_teacher_forced_loss_equals_cell_by_cell(model):
    cfg = RunConfig(model=model, n_nodes=120, connectivity=0.05, hidden=8)
    pol, params, gd = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))
    u = jax.random.normal(jax.random.key(1), (3, 5, 2))
    m = nnx.merge(gd, params["trainable"], params["fixed"])
    fast = teacher_forced_outputs(m, u)
    carry, ys = m.initialize_carry((3,)), []
    for t in range(5):
        carry, y = m(carry, u[:, t])
        ys.append(y)
    np.testing.assert_allclose(fast, jnp.stack(ys, 1), atol=1e-5)
    tgt = jnp.zeros((3, 5, 48, 2))
    a = loss_fn(params["trainable"], params["fixed"], gd, u, tgt, jax.random.key(0), "teacher", 0.0)
    assert float(a) == pytest.approx(float(jnp.mean(fast ** 2)), rel=1e-5)


def test_windows_stride_and_goal_padding():
    pos = np.cumsum(np.ones((2, 1000, 2), np.float32), axis=1)
    w = make_windows(pos, 49, stride=48, n_windows=21)
    assert w.inputs.shape == (2, 21, 2) and w.targets.shape == (2, 21, 48, 2)
    np.testing.assert_array_equal(w.inputs[:, 1:], w.targets[:, :-1, -1])  # last target = next input
    assert float(w.inputs[0, 20, 0]) == 961.0 and float(w.targets[0, 20, -1, 0]) == 1000.0  # held goal
    paper = make_windows(pos, 49)
    np.testing.assert_array_equal(make_windows(pos, 49, stride=49).inputs, paper.inputs)
    assert paper.inputs.shape == (2, 20, 2)
    with pytest.raises(InvalidCurveError):
        make_windows(pos, 49, stride=50)
    assert RunConfig(window_stride=48, n_windows=21).windows(pos).inputs.shape == (2, 21, 2)


def test_ridge_path_matches_ridge():
    from train.grid import ridge_path
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(30, 80)), rng.normal(size=(30, 4))
    for lam, (w, b) in zip((1e-6, 1e-2, 1.0), ridge_path(x, y, (1e-6, 1e-2, 1.0))):
        w0, b0 = ridge(x, y, lam)
        np.testing.assert_allclose(w, w0, atol=1e-6)
        np.testing.assert_allclose(b, b0, atol=1e-6)


def test_grid_search_small_ranks_and_reference():
    from train.grid import esn_grid_search
    base = RunConfig(model="esn", shape="LShape", n_nodes=300, connectivity=0.03, window_stride=48, n_windows=21)
    rows = esn_grid_search(base, dict(spectral_radius=(0.5,), leak=(0.5, 1.0), input_scale=(1.0,), ridge=(1e-6, 1e-2)),
                           log=lambda *a: None)
    assert len(rows) == 4 and [r["frechet"] for r in rows] == sorted(r["frechet"] for r in rows)
    assert 0 < rows[0]["frechet"] < 10  # LShape extent is ~±50: a fitted ESN draws the L
