"""The Pallas reservoir kernels (interpret mode on the CPU) vs the JAX gather and the dense matrix.

Values and ``jax.grad`` of the ELL product and of the fused leaky step, in both layouts (SpMV below
``SPMM_MIN_BATCH`` states, SpMM from it), with N and k that are not multiples of the blocks; vmap
over states and over matrices; a recurrent chain and a whole ESL drawing; and the GPU lowering
(Pallas -> Triton IR for CUDA, made on this CPU through ``jax.export``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import export

from esl_mjx.data.windows import Normaliser
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.rollout import make_rollout
from esl_mjx.models import pallas_kernel as P
from esl_mjx.models import reservoir as R

TOL = dict(rtol=1e-5, atol=1e-5)


@pytest.fixture
def backend():
    """Sets a matvec backend for the test, restores the previous one after."""
    old = R.set_matvec_backend("gather")
    yield R.set_matvec_backend
    R.set_matvec_backend(old)


def _both(backend, f, *args):
    """``f(*args)`` traced with the gather, then with the Pallas kernel (fresh jits)."""
    out = {}
    for b in ("gather", "pallas"):
        backend(b)
        out[b] = jax.jit(lambda *a: f(*a))(*args)  # a fresh function: jit's cache would reuse the first trace
    assert "pallas_call" in str(jax.make_jaxpr(f)(*args))  # (backend still "pallas") the kernel is what ran
    return out["gather"], out["pallas"]


# n = 100 and 200 are not multiples of the 32-row block; n = 256 at p = 0.2 has k ~ 70 (three 32-wide chunks)
CASES = [(100, 0.1, "bernoulli"), (200, 0.05, "fixed"), (256, 0.2, "bernoulli")]


@pytest.mark.parametrize("n,p,topology,batch", [(*c, b) for c in CASES for b in [(), (3,)]]
                         + [(*CASES[0], (P.SPMM_MIN_BATCH + 6,)), (*CASES[2], (P.SPMM_MIN_BATCH,))])
def test_product_and_grad_vs_gather_and_dense(n, p, topology, batch, backend):
    res = R.build_reservoir(1, n=n, p=p, spectral_radius=0.9, topology=topology)
    dense = np.asarray(R.ell_to_dense(res.w), np.float64)
    x = jax.random.normal(jax.random.key(n), (*batch, n))
    f = lambda x: jnp.sum(jnp.sin(R.ell_matvec(x, res.w)))
    (y0, g0), (y1, g1) = _both(backend, lambda x: (R.ell_matvec(x, res.w), jax.grad(f)(x)), x)
    xd = np.asarray(x, np.float64)
    np.testing.assert_allclose(y1, xd @ dense.T, **TOL)
    np.testing.assert_allclose(g1, np.cos(xd @ dense.T) @ dense, **TOL)  # W^T g through the transpose
    np.testing.assert_allclose(y1, y0, **TOL)
    np.testing.assert_allclose(g1, g0, **TOL)
    # the module's own custom_vjp gives the same
    np.testing.assert_allclose(jax.grad(lambda x: jnp.sum(jnp.sin(P.ell_matvec(x, *res.w))))(x), g1, **TOL)


@pytest.mark.parametrize("batch", [(), (2, 3), (P.SPMM_MIN_BATCH,)])
def test_fused_leaky_step_values_and_grads(batch, backend):
    n = 200
    res = R.build_reservoir(2, n=n, p=0.05, leak=0.3, spectral_radius=0.9)
    kx, kd = jax.random.split(jax.random.key(1))
    x, d = jax.random.normal(kx, (*batch, n)), jax.random.normal(kd, (*batch, n))
    loss = lambda x, d, a: jnp.sum(jnp.sin(R.leaky_step(res._replace(leak=a), x, d)))
    backend("pallas")
    assert "pallas_call" in str(jax.make_jaxpr(R.leaky_step)(res, x, d))  # the fused path is the one tested
    (y0, g0), (y1, g1) = _both(backend, lambda x, d, a: (R.leaky_step(res._replace(leak=a), x, d),
                                                         jax.grad(loss, (0, 1, 2))(x, d, a)), x, d, res.leak)
    dense = np.asarray(R.ell_to_dense(res.w), np.float64)
    xd, dd = np.asarray(x, np.float64), np.asarray(d, np.float64)
    z = np.tanh(dd + xd @ dense.T)
    y = 0.7 * xd + 0.3 * z
    h = np.cos(y) * 0.3 * (1 - z * z)  # the hand-derived VJP, float64
    want = (0.7 * np.cos(y) + h @ dense, h, np.sum(np.cos(y) * (z - xd)))
    np.testing.assert_allclose(y1, y, **TOL)
    np.testing.assert_allclose(y1, y0, **TOL)
    for a, b, c in zip(g1, g0, want):
        np.testing.assert_allclose(a, c, rtol=1e-5, atol=1e-4 if np.ndim(c) == 0 else 1e-5)
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-4 if np.ndim(c) == 0 else 1e-5)


def test_vmap_over_states_and_matrices(backend):
    res, other = (R.build_reservoir(s, n=96, p=0.1, topology="fixed") for s in (3, 4))
    w2 = jax.tree.map(lambda a, b: jnp.stack([a, b]), res.w, other.w)  # fixed fan-in: same width
    x = jax.random.normal(jax.random.key(0), (2, 5, 96))
    f = lambda x, w: (jax.vmap(R.ell_matvec, in_axes=(0, None))(x, w.__class__(*(a[0] for a in w))),
                      jax.vmap(R.ell_matvec)(x, w))
    (a0, b0), (a1, b1) = _both(backend, f, x, w2)
    np.testing.assert_allclose(a1, a0, **TOL)
    np.testing.assert_allclose(b1, b0, **TOL)
    np.testing.assert_allclose(b1[1], np.asarray(x[1]) @ np.asarray(R.ell_to_dense(other.w)).T, **TOL)


def test_recurrent_chain_gradient_scan_vs_python_loop(backend):
    """8 leaky steps in a ``lax.scan`` (Pallas) vs a Python loop (gather): value and gradient wrt x0, drives."""
    n, steps = 96, 8
    res = R.build_reservoir(5, n=n, p=0.08, spectral_radius=0.9)
    x0 = jax.random.normal(jax.random.key(2), (3, n))
    drives = 0.5 * jax.random.normal(jax.random.key(3), (steps, 3, n))

    def scanned(x0, drives):
        xs = jax.lax.scan(lambda x, d: (R.leaky_step(res, x, d),) * 2, x0, drives)[1]
        return jnp.sum(xs ** 2)

    def looped(x0, drives):
        x, total = x0, 0.0
        for t in range(steps):
            x = R.leaky_step(res, x, drives[t])
            total = total + jnp.sum(x ** 2)
        return total

    backend("pallas")
    v1, g1 = jax.jit(jax.value_and_grad(scanned, (0, 1)))(x0, drives)
    backend("gather")
    v0, g0 = jax.jit(jax.value_and_grad(looped, (0, 1)))(x0, drives)
    np.testing.assert_allclose(v1, v0, rtol=1e-5)
    for a, b in zip(g1, g0):
        np.testing.assert_allclose(a, b, **TOL)


def test_esl_drawing_same_with_pallas(backend):
    cfg = RunConfig(model="esl", reservoir=ReservoirConfig(n_nodes=96))
    pol, params, _ = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))
    start = jnp.array([[0.3, -0.2], [0.1, 0.4]])
    outs = []
    for b in ("gather", "pallas"):
        backend(b)
        outs.append(make_rollout(pol, 6, noisy=False)(params, start))
    assert outs[0].shape == (2, 1 + 6 * pol.stride, 2)
    np.testing.assert_allclose(outs[1], outs[0], **TOL)


@pytest.mark.parametrize("batch", [1, 1024])
def test_lowers_to_triton_for_cuda(batch):
    """The GPU path lowers on this CPU: forward (fused step) and backward (transposed product) are
    one Triton kernel each at the paper's size, N = 5000, 1% (Bernoulli: k = 84, not a power of two)."""
    res = R.build_reservoir(0, n=5000, p=0.01)
    f = lambda x, d: jax.grad(lambda x, d: jnp.sum(P.leaky_step(x, d, res.leak, *res.w)), (0, 1))(x, d)
    spec = jax.ShapeDtypeStruct((batch, 5000), jnp.float32)
    P._state["triton"] = True
    try:
        exp = export.export(jax.jit(f), platforms=["cuda"],
                            disabled_checks=[export.DisabledSafetyCheck.custom_call("__gpu$xla.gpu.triton")])(spec, spec)
    finally:
        P._state.pop("triton")
    text = exp.mlir_module()
    assert text.count("@__gpu$xla.gpu.triton") == 2, text.count("@__gpu$xla.gpu.triton")
    assert "stablehlo.gather" not in text  # no XLA gather left beside the kernels


def test_auto_never_picks_pallas_on_the_cpu(backend):
    backend("auto")
    assert R.matvec_backend() in ("native", "host") and "pallas" not in R.runnable_backends()
    assert P.available()  # interpret mode always runs
    with pytest.raises(Exception, match="pallas"):
        R.set_matvec_backend("triton")  # the typed error lists the backends, pallas among them


@pytest.mark.parametrize("k", [1, 16, 32, 33, 50, 84])
def test_native_one_state_kernel_every_row_width(k):
    """The CPU batch-1 kernel (AVX-512: 32-wide main loop, one 16-wide step, a masked tail)
    vs NumPy in float64, for widths that hit each branch alone and together."""
    from esl_mjx.models import ell_kernel

    if not ell_kernel.available():
        pytest.skip("no C++ compiler here")
    n = 300
    rng = np.random.default_rng(k)
    idx = rng.integers(0, n, (n, k)).astype(np.int32)
    val = rng.uniform(-0.5, 0.5, (n, k)).astype(np.float32)
    x = rng.normal(size=n).astype(np.float32)
    want = np.einsum("ij,ij->i", val.astype(np.float64), x.astype(np.float64)[idx])
    got = ell_kernel.ell_matvec_native(jnp.asarray(x), jnp.asarray(idx), jnp.asarray(val))
    np.testing.assert_allclose(got, want, **TOL)


@pytest.fixture
def fresh_probe():
    """No availability verdict yet (as in a new process); the previous one restored after."""
    saved = P._state.pop("ok", None)
    yield
    P._state.pop("ok", None)
    if saved is not None:
        P._state["ok"] = saved


def test_probe_asked_inside_a_trace_runs_eagerly_and_caches_the_truth(fresh_probe, recwarn):
    """A model step is usually traced before anything asks for the backend, so the first ``available()``
    comes from inside ``jit`` (and ``scan``, ``vmap``): the probe must still run, and its verdict hold."""
    seen = []
    jax.jit(lambda x: (seen.append(P.available()), x)[1])(jnp.ones(2))
    jax.vmap(lambda x: (seen.append(P.available()), x)[1])(jnp.ones((2, 2)))
    assert seen == [True, True] and P._state["ok"] is True
    assert P.available()  # eager, after: the truth (interpret mode runs here)
    assert not [w for w in recwarn if issubclass(w.category, P.PallasKernelWarning)]


def test_a_tracer_failure_is_never_cached_a_kernel_failure_is(fresh_probe, monkeypatch):
    real = P.matvec
    monkeypatch.setattr(P, "matvec", lambda x, idx, val: real(x, idx, val) * float(x.sum()))  # concretises: fails traced
    with pytest.warns(P.PallasKernelWarning, match="ConcretizationTypeError"):
        assert not P.available()
    assert "ok" not in P._state  # asked again next time
    monkeypatch.setattr(P, "matvec", lambda x, idx, val: real(x, idx, val) + 1.0)  # a kernel that computes wrong
    with pytest.warns(P.PallasKernelWarning, match="wrong values"):
        assert not P.available()
    assert P._state["ok"] is False
    monkeypatch.setattr(P, "matvec", real)
    assert not P.available()  # the verdict on the kernel stands for the process


def _esl_step_jaxpr_and_chunk(batch: int):
    cfg = RunConfig(model="esl", reservoir=ReservoirConfig(n_nodes=96))
    pol, params, _ = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))
    pos = jax.random.normal(jax.random.key(3), (batch, 2)) * 0.5
    carry = pol.init_carry(params, (batch,))
    step = lambda p, c, x: pol.policy_step(p, c, x)
    return str(jax.make_jaxpr(step)(params, carry, pos)), jax.jit(step)(params, carry, pos)


def test_esl_step_asked_for_the_kernel_traces_it_and_matches_the_gather(backend):
    backend("gather")
    text, (c0, y0) = _esl_step_jaxpr_and_chunk(3)
    assert "pallas_call" not in text
    backend("pallas")
    text, (c1, y1) = _esl_step_jaxpr_and_chunk(3)
    assert "pallas_call" in text
    np.testing.assert_allclose(y1, y0, **TOL)
    np.testing.assert_allclose(c1, c0, **TOL)


def test_esl_matvec_environment_variable_selects_the_kernel():
    import os
    import subprocess
    import sys

    code = ("import jax.numpy as jnp\nfrom esl_mjx.models import reservoir as R\n"
            "from esl_mjx.data.windows import Normaliser\nfrom esl_mjx.learn.config import ReservoirConfig, RunConfig\n"
            "from esl_mjx.learn.policies import init_policy\nimport jax\n"
            "cfg = RunConfig(model='esl', reservoir=ReservoirConfig(n_nodes=64))\n"
            "pol, params, _ = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))\n"
            "c = pol.init_carry(params, (2,))\n"
            "print(R.matvec_backend(), 'pallas_call' in str(jax.make_jaxpr(pol.policy_step)(params, c, jnp.zeros((2, 2)))))\n")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "ESL_MATVEC": "pallas"},
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["pallas", "True"]
