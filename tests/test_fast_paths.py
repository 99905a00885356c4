"""Native (C++ FFI) and host (SciPy) matvecs vs the JAX gather, the teacher-forced fast loss, windows options, ridge path, grid."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from esl_mjx.models import reservoir as R
from esl_mjx.errors import InvalidConfigError, InvalidCurveError, NativeKernelUnavailableError
from esl_mjx.models.esn import ridge
from esl_mjx.learn.policies import init_policy
from esl_mjx.models.reservoir import Ell
from esl_mjx.learn.config import DataConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.training import loss_fn, teacher_forced_outputs
from esl_mjx.data.windows import Normaliser, make_windows


@pytest.fixture
def gather_then_host():
    old = R.set_matvec_backend("gather")
    yield
    R.set_matvec_backend(old)


@pytest.mark.parametrize("kernel", ["host", "native"])
@pytest.mark.parametrize("topology", ["bernoulli", "fixed"])
def test_cpu_matvecs_equal_gather_with_grad_and_vmap(topology, kernel, gather_then_host):
    res = R.build_reservoir(3, n=300, p=0.05, topology=topology)
    x = jax.random.normal(jax.random.key(0), (4, 3, 300))
    other = R.build_reservoir(4, n=300, p=0.05, topology=topology).w
    pad = lambda a, k: jnp.pad(a, ((0, 0), (0, k - a.shape[1])))  # same width to stack: two matrices under vmap
    w2 = jax.tree.map(lambda a, b: jnp.stack([pad(a, max(a.shape[1], b.shape[1])), pad(b, max(a.shape[1], b.shape[1]))]),
                      res.w, other)
    R.register_host(Ell(*(a[1] for a in w2)))
    f = lambda x, w: jnp.sum(jnp.sin(R.ell_matvec(x, w)))
    outs = {}
    for b in ("gather", kernel):
        R.set_matvec_backend(b)
        outs[b] = (jax.jit(R.ell_matvec)(x, res.w), jax.jit(jax.grad(f))(x, res.w),
                   jax.vmap(R.ell_matvec, in_axes=(0, None))(x, res.w),
                   jax.vmap(R.ell_matvec, in_axes=(None, 0))(x, w2), jax.vmap(R.ell_matvec)(x[:2], w2))
    dense = np.asarray(R.ell_to_dense(res.w))
    np.testing.assert_allclose(outs[kernel][0], np.asarray(x) @ dense.T, atol=1e-5)
    np.testing.assert_allclose(outs[kernel][1], np.cos(np.asarray(x) @ dense.T) @ dense, atol=1e-5)  # W^T g
    for a, b in zip(outs["gather"], outs[kernel]):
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


def test_auto_backend_is_native_on_the_cpu(gather_then_host):
    res = R.build_reservoir(5, n=200, p=0.05)
    R.set_matvec_backend("auto")
    for batch in (1, 7):
        jaxpr = str(jax.make_jaxpr(R.ell_matvec)(jnp.ones((batch, 200)), res.w))
        if jax.default_backend() == "cpu":
            assert "ffi_call" in jaxpr and "gather" not in jaxpr
        else:
            assert "gather" in jaxpr
    # a GPU: Pallas where it compiles, kept off below PALLAS_MIN_BATCH states (the gather above)
    gpu_first = ["pallas"] if jax.default_backend() == "gpu" and R.pallas_kernel.available() else []
    expected = ["native", "host", "gather"] if jax.default_backend() == "cpu" else gpu_first + ["gather"]
    assert R.runnable_backends() == expected and R.matvec_backend() == expected[0]
    x = jax.random.normal(jax.random.key(1), (7, 200))
    np.testing.assert_allclose(R.ell_matvec(x[:1], res.w), R.ell_matvec(x, res.w)[:1], atol=1e-5)


def test_native_kernel_batches_of_any_size_match_dense(gather_then_host):
    # One state, a partial block of 16, several blocks split over the threads; k not a multiple of 4.
    res = R.build_reservoir(6, n=257, p=0.03)
    assert res.w.indices.shape[1] % 4 != 0 or res.w.t_indices.shape[1] % 4 != 0
    dense = np.asarray(R.ell_to_dense(res.w))
    R.set_matvec_backend("native")
    for shape in ((257,), (1, 257), (5, 257), (16, 257), (2, 37, 257), (100, 257)):
        x = jax.random.normal(jax.random.key(shape[0]), shape)
        np.testing.assert_allclose(R.ell_matvec(x, res.w), np.asarray(x) @ dense.T, atol=1e-5)


def test_native_kernel_on_ragged_rows(gather_then_host):
    """Rows of every length around the loops' group of four, rows holding column 0 (where the padding
    points), an empty row and the fullest row, against the dense product, one state and a batch (both
    loops) and the transpose; x at column 0 is large, so a padding entry counted with a non-zero
    weight, or a stored entry dropped, shows."""
    import scipy.sparse as sp

    n, rows = 40, {}
    for i, length in enumerate([0, 1, 2, 3, 4, 5, 7, 8, 9, 12, 13, 39, 40]):
        rows[i] = list(range(length))  # columns 0.. (length - 1): column 0 real, at slot 0
    for i, length in enumerate([1, 3, 4, 5, 8, 9], start=20):
        rows[i] = list(range(1, length + 1))  # no column 0
    r, c = zip(*[(i, j) for i, cols in rows.items() for j in cols])
    rng = np.random.default_rng(0)
    m = sp.csr_matrix((rng.uniform(0.5, 1.5, len(r)), (r, c)), shape=(n, n))
    w = R.ell_from_csr(m)
    assert w.indices.shape[1] == 40  # the fullest row: every other row padded
    dense = m.toarray()
    R.set_matvec_backend("native")
    for shape in ((n,), (20, n)):
        x = rng.normal(size=shape).astype(np.float32)
        x[..., 0] = 1e3
        np.testing.assert_allclose(R.ell_matvec(jnp.asarray(x), w), x @ dense.T, rtol=1e-5, atol=1e-3)
        v = rng.normal(size=shape).astype(np.float32)
        v[..., 0] = 1e3  # the transpose's column 0 (its rows' padding column) large as well
        g = jax.vjp(lambda x: R.ell_matvec(x, w), jnp.asarray(x))[1](jnp.asarray(v))[0]  # W^T v: the transpose's rows
        np.testing.assert_allclose(g, v @ dense, rtol=1e-5, atol=1e-3)


def test_auto_backend_without_a_compiler_falls_back_to_scipy(tmp_path, monkeypatch, gather_then_host):
    # No C++ compiler and no cached library: one warning, then SciPy for a batch and the gather
    # for one state; asking for "native" by name is a typed error naming the compiler's failure.
    from esl_mjx.models import ell_kernel
    monkeypatch.setattr(ell_kernel, "_state", {})
    monkeypatch.setenv("ESL_MJX_CACHE", str(tmp_path))
    monkeypatch.setenv("CXX", "/bin/false")
    res = R.build_reservoir(5, n=203, p=0.05)  # shapes no earlier test traced (JAX caches traces)
    R.set_matvec_backend("auto")
    with pytest.warns(ell_kernel.NativeKernelWarning, match="/bin/false"):
        assert not ell_kernel.available()
    if jax.default_backend() == "cpu":
        assert R.matvec_backend() == "host" and R.runnable_backends() == ["host", "gather"]
        assert "pure_callback" in str(jax.make_jaxpr(R.ell_matvec)(jnp.ones((7, 203)), res.w))
    assert "gather" in str(jax.make_jaxpr(R.ell_matvec)(jnp.ones((1, 203)), res.w))
    R.set_matvec_backend("native")
    with pytest.raises(NativeKernelUnavailableError, match="/bin/false"):
        R.ell_matvec(jnp.ones(203), res.w)
    assert list(tmp_path.iterdir()) == []  # nothing half-written in the cache


@pytest.mark.parametrize("model", ["esl", "ff", "esn"])
def test_fast_teacher_forced_loss_equals_cell_by_cell(model):
    cfg = RunConfig(model=model, hidden=8, reservoir=ReservoirConfig(n_nodes=120, connectivity=0.05))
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
    assert RunConfig(data=DataConfig(window_stride=48, n_windows=21)).windows(pos).inputs.shape == (2, 21, 2)


def test_ridge_path_matches_ridge():
    from esl_mjx.learn.grid_search import ridge_path
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(30, 80)), rng.normal(size=(30, 4))
    for lam, (w, b) in zip((1e-6, 1e-2, 1.0), ridge_path(x, y, (1e-6, 1e-2, 1.0))):
        w0, b0 = ridge(x, y, lam)
        np.testing.assert_allclose(w, w0, atol=1e-6)
        np.testing.assert_allclose(b, b0, atol=1e-6)


def test_grid_search_small_ranks_and_reference():
    from esl_mjx.learn.grid_search import esn_grid_search
    base = RunConfig(model="esn", shape="LShape", reservoir=ReservoirConfig(n_nodes=300, connectivity=0.03),
                     data=DataConfig(window_stride=48, n_windows=21))
    rows = esn_grid_search(base, dict(spectral_radius=(0.5,), leak=(0.5, 1.0), input_scale=(1.0,), ridge=(1e-6, 1e-2)),
                           log=lambda *a: None)
    assert len(rows) == 4 and [r["frechet"] for r in rows] == sorted(r["frechet"] for r in rows)
    assert 0 < rows[0]["frechet"] < 10  # LShape extent is ~±50: a fitted ESN draws the L
