"""ESL cell, FF, ESN ridge, temporal ensembling and the Policy interface, on tiny models."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compile_log import compile_log
from finite_differences import directional, grad_along
from flax import nnx

from esl_mjx.models import esn, temporal_ensemble as te
from esl_mjx.models.esl import Fixed
from esl_mjx.models.policy import count_trainable
from esl_mjx.learn.policies import init_policy
from esl_mjx.models.reservoir import ell_to_dense
from esl_mjx.learn.rollout import make_rollout, rollout
from esl_mjx.learn.config import DataConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.training import init_train_state, loss_fn, make_train_step
from esl_mjx.data.windows import Normaliser

TINY = dict(hidden=8, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
NORM = Normaliser(jnp.array([1.0, -2.0]), jnp.asarray(10.0))


def _policy(model, **kw):
    return init_policy(RunConfig(model=model, **(TINY | kw)), NORM)


def test_esl_cell_matches_numpy_reference():
    pol, params, gd = _policy("esl")
    layer = nnx.merge(gd, params["trainable"], params["fixed"])
    res = layer.reservoir()
    w, win = np.asarray(ell_to_dense(res.w)), np.asarray(res.w_in)
    u = jnp.array([[0.3, -0.2]])
    x0 = jnp.full((1, 64), 0.05)
    x1, y = layer(x0, u)
    ref = 0.75 * x0 + 0.25 * np.tanh(u @ win.T + layer.embed(u) + x0 @ w.T)
    np.testing.assert_allclose(x1, ref, atol=1e-6)
    assert y.shape == (1, 48, 2)
    np.testing.assert_allclose(y, layer.readout(x1), atol=1e-6)


def test_fixed_parts_are_not_params_and_never_change():
    cfg = RunConfig(model="esl", **TINY, optimiser=OptimiserConfig(steps=2))
    pol, params, gd = init_policy(cfg, NORM)
    assert all(isinstance(v, Fixed) for v in jax.tree.leaves(params["fixed"], is_leaf=lambda v: isinstance(v, nnx.Variable)))
    assert count_trainable(params) == (2 * 8 + 8 + 8 * 64 + 64) + (64 * 8 + 8 + 8 * 96 + 96)
    state = init_train_state(cfg, params["trainable"])
    step = jax.jit(make_train_step(gd, cfg))
    x = jax.random.normal(jax.random.key(0), (3, 4, 2)) * 0.5
    before = jax.tree.map(np.asarray, params["fixed"])
    state2, _ = step(state, params["fixed"], x, jnp.zeros((3, 4, 48, 2)))
    jax.tree.map(np.testing.assert_array_equal, before, jax.tree.map(np.asarray, params["fixed"]))
    assert not np.allclose(jax.tree.leaves(state2.trainable)[0], jax.tree.leaves(state.trainable)[0])


def test_bptt_gradient_matches_finite_differences():
    jax.config.update("jax_enable_x64", True)
    try:
        pol, params, gd = _policy("esl")
        tr, fx = jax.tree.map(lambda a: a.astype(jnp.float64) if a.dtype == jnp.float32 else a,
                              (params["trainable"], params["fixed"]))
        x = jax.random.normal(jax.random.key(1), (2, 5, 2), jnp.float64) * 0.5
        t = jax.random.normal(jax.random.key(2), (2, 5, 48, 2), jnp.float64) * 0.1
        f = lambda tr: loss_fn(tr, fx, gd, x, t, jax.random.key(0), "teacher", 0.0)
        g = jax.grad(f)(tr)
        leaves, treedef = jax.tree.flatten(tr)
        gl = jax.tree.leaves(g)
        for li in (0, 1):  # the embedding's first layer: gradient flows back through the reservoir
            e = [np.zeros(leaf.shape) for leaf in leaves]  # the unit direction of entry 3 of leaf li
            e[li].flat[3] = 1.0
            fd = directional(f, tr, jax.tree.unflatten(treedef, e), 1e-6)
            assert float(np.asarray(gl[li]).flat[3]) == pytest.approx(fd, rel=1e-5, abs=1e-10)
    finally:
        jax.config.update("jax_enable_x64", False)


def test_ridge_matches_numpy_lstsq():
    rng = np.random.default_rng(0)
    for s, n in [(30, 80), (200, 20)]:  # dual and primal branches
        x, y, lam = rng.normal(size=(s, n)), rng.normal(size=(s, 3)), 0.1
        w, b = esn.ridge(x, y, lam)
        xa = np.concatenate([x, np.ones((s, 1))], 1)
        ref = np.linalg.lstsq(np.concatenate([xa, np.sqrt(lam) * np.eye(n + 1)]),
                              np.concatenate([y, np.zeros((n + 1, 3))]), rcond=None)[0]
        np.testing.assert_allclose(np.concatenate([w, b[None]]), ref, atol=1e-8)


def test_esn_fit_washout_and_teacher_forced_fit():
    pol, params, gd = _policy("esn")
    layer = nnx.merge(gd, params["trainable"], params["fixed"])
    x = jax.random.normal(jax.random.key(0), (4, 6, 2)) * 0.5
    states = esn.harvest_states(layer, x)
    y = jnp.einsum("dwn,nk->dwk", states, jax.random.normal(jax.random.key(1), (64, 96))).reshape(4, 6, 48, 2)
    esn.fit_readout(layer, x, y, lam=1e-10, washout=2)
    _, pred = layer(states[:, 3 - 1], x[:, 3])  # state after window 3, teacher forced
    np.testing.assert_allclose(pred, y[:, 3], atol=2e-3)
    with pytest.raises(Exception):
        esn.fit_readout(layer, x, y, lam=1.0, washout=6)


def test_ensemble_hand_computed():
    m = 0.5
    st = te.init_state((), history=3, chunk=4, dim=1)
    outs = []
    for v in (1.0, 2.0, 4.0):
        st, out = te.update(st, jnp.full((4, 1), v) + jnp.arange(4.0)[:, None], period=2, m=m)
        outs.append(out[:, 0])
    # third query: point 0 is covered by chunk 2 (oldest, idx 2: 2+2=4) and chunk 3 (newest, idx 0: 4).
    w0, w1 = 1.0, np.exp(-m)
    np.testing.assert_allclose(outs[2][0], (w0 * 4.0 + w1 * 4.0) / (w0 + w1), rtol=1e-6)
    np.testing.assert_allclose(outs[1][:2], (w0 * np.array([3.0, 4.0]) + w1 * np.array([2.0, 3.0])) / (w0 + w1), rtol=1e-6)
    np.testing.assert_allclose(outs[2][2:], [6.0, 7.0])  # only the newest reaches that far


def test_ensemble_zero_actions_are_valid():
    st = te.init_state((), history=2, chunk=4, dim=1)
    st, _ = te.update(st, jnp.zeros((4, 1)), period=2, m=0.0)
    _, out = te.update(st, jnp.full((4, 1), 2.0), period=2, m=0.0)
    np.testing.assert_allclose(out[:2, 0], [1.0, 1.0])  # a genuine zero action is averaged in


@pytest.mark.parametrize("model", ["esl", "esn", "ff", "ff_ens"])
def test_rollout_scan_matches_python_loop(model):
    pol, params, gd = _policy(model, ens_period=16)
    start = jnp.array([[5.0, 3.0], [-4.0, 1.0]])
    out = rollout(pol, params, start, 4)
    carry, pos, ref = pol.init_carry(params, (2,)), start, [start[:, None]]
    for _ in range(4):
        carry, chunk = pol.policy_step(params, carry, pos)
        ref.append(chunk[:, : pol.stride])
        pos = chunk[:, pol.stride - 1]
    np.testing.assert_allclose(out, jnp.concatenate(ref, 1), atol=1e-5)
    assert out.shape == (2, 1 + 4 * pol.stride, 2)
    flat = rollout(pol, params, start, 4, unroll=True)  # straight-line code: the same drawing
    np.testing.assert_allclose(flat, out, atol=1e-5)


def test_jitted_drawing_does_not_recompile():
    pol, params, gd = _policy("esl")
    draw = make_rollout(pol, 21)
    start = jnp.zeros((1, 2))
    draw(params, start, jax.random.key(0), 0.0)
    start2, key2 = jax.block_until_ready((start + 1.0, jax.random.key(1)))
    new_params = {**params, "trainable": jax.tree.map(lambda a: a * 1.5, params["trainable"])}
    with compile_log() as compiles:
        draw(new_params, start2, key2, 0.5)  # new values of every argument, same shapes
    assert compiles == []
    assert draw._cache_size() == 1


def test_train_step_does_not_recompile():
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser, normalise
    data = lasa.load("Sshape")
    norm = fit_normaliser(data.pos)
    cfg = RunConfig(model="esl", **TINY, data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02,
                                                         noise_from_window=1))
    win = cfg.windows(normalise(jnp.asarray(data.pos, jnp.float32), norm))
    _, params, gd = init_policy(cfg, norm)
    step = jax.jit(make_train_step(gd, cfg), donate_argnums=0)
    state, m0 = step(init_train_state(cfg, params["trainable"]), params["fixed"], win.inputs, win.targets)
    shifted = jax.block_until_ready(win.inputs + 0.01)
    with compile_log() as compiles:
        for _ in range(3):  # the schedule's step counter, the PRNG key and the data all change
            state, m = step(state, params["fixed"], shifted, win.targets)
        jax.block_until_ready(m)
    assert compiles == [] and step._cache_size() == 1  # a fresh closure: its own cache
    assert int(state.step) == 4 and float(m["loss"]) != float(m0["loss"])


def test_grad_through_policy_in_scan():
    pol, params, gd = _policy("esl")

    def loss(trainable):
        p = {**params, "trainable": trainable}
        return jnp.sum(rollout(pol, p, jnp.ones((1, 2)), 3) ** 2)

    g = jax.grad(loss)(params["trainable"])
    assert all(np.isfinite(np.asarray(a)).all() for a in jax.tree.leaves(g))
    assert any(np.abs(np.asarray(a)).max() > 0 for a in jax.tree.leaves(g))


# --- ESL warm start: g_θ = W_lin x + b + MLP(x), fitted as the ESN, then fine-tuned by BPTT ---

WARM = dict(readout=ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=1e-6),
            data=DataConfig(input_noise=0.02, noise_from_window=1, window_stride=48, n_windows=21))


def _warm_esl_and_esn(noise=0.02):
    from esl_mjx.data import lasa
    from esl_mjx.learn.pipeline import fit_esn_readout
    from esl_mjx.learn.training import teacher_forced_outputs
    from esl_mjx.data.windows import fit_normaliser, normalise
    data = lasa.load("Sshape")
    norm = fit_normaliser(data.pos)
    kw = dict(TINY, reservoir=ReservoirConfig(n_nodes=200, connectivity=0.05), readout=WARM["readout"],
              data=dataclasses.replace(WARM["data"], input_noise=noise))
    cfg_l = RunConfig(model="esl", **kw)
    cfg_n = RunConfig(model="esn", **dict(kw, readout=ReadoutConfig(ridge=WARM["readout"].ridge)))
    win = cfg_l.windows(normalise(jnp.asarray(data.pos, jnp.float32), norm))
    out = {}
    for cfg in (cfg_l, cfg_n):
        pol, params, gd = init_policy(cfg, norm)
        trainable = fit_esn_readout(cfg, gd, params, win.inputs, win.targets)
        out[cfg.model] = (pol, {**params, "trainable": trainable}, gd, cfg)
    return out, win, teacher_forced_outputs


def test_warm_started_esl_is_the_fitted_esn():
    out, win, tf = _warm_esl_and_esn()
    (pl, ppl, gl, _), (pn, ppn, gn, _) = out["esl"], out["esn"]
    esl_m = nnx.merge(gl, ppl["trainable"], ppl["fixed"])
    esn_m = nnx.merge(gn, ppn["trainable"], ppn["fixed"])
    # the residual branches contribute exactly 0 at init
    assert float(jnp.abs(esl_m.embed(win.inputs)).max()) == 0.0
    assert float(jnp.abs(esl_m.readout.mlp(jnp.ones((3, 200)))).max()) == 0.0
    # same reservoir, same ridge fit: teacher-forced chunks and the closed-loop drawing agree
    np.testing.assert_allclose(tf(esl_m, win.inputs), tf(esn_m, win.inputs), atol=1e-5)
    start = jnp.asarray([[-30.0, 5.0], [10.0, -40.0]])
    np.testing.assert_allclose(rollout(pl, ppl, start, 21), rollout(pn, ppn, start, 21), atol=1e-3)
    # parameter counts at N = 200, hidden 8: ESN 200*96 + 96; ESL adds f_θ 2-8-200 and the MLP 200-8-96
    assert count_trainable(ppn) == 200 * 96 + 96
    assert count_trainable(ppl) == 200 * 96 + 96 + (2 * 8 + 8 + 8 * 200 + 200) + (200 * 8 + 8 + 8 * 96 + 96)


@pytest.mark.parametrize("backend", ["gather", "native"])
def test_warm_start_finetune_lowers_training_loss(backend):
    # noise-free, so the loss is deterministic: the ridge fit is the linear path's least-squares
    # optimum and BPTT (AdamW, peak 1e-5) still lowers it through f_θ and the MLP branch. The linear
    # path is frozen, as in the multi-task default: at its optimum its gradient is rounding noise,
    # which AdamW scales to full-size steps. The branches' gradients are small too, so the curve is not
    # monotone (on the AMD EPYC, every 10 steps: gather 1.000, 0.971, 0.965, 0.959, 0.953, 1.011;
    # native 1.001, 0.973, 0.963, 0.972, 0.965, 0.956): the test asserts the best of the six
    # checkpoints, not the last. (With input noise, or the paper's peak 1e-3, the steps are not
    # rounding-limited: docs/results/esl_recipe.md.)
    from esl_mjx.models.reservoir import set_matvec_backend
    out, win, _ = _warm_esl_and_esn(noise=0.0)
    _, params, gd, cfg = out["esl"]
    cfg = dataclasses.replace(cfg, optimiser=dataclasses.replace(cfg.optimiser, steps=60, warmup_steps=2, decay_steps=58,
                                                                 lr_peak=1e-5, module_lr=(("readout.linear", 0.0),)))
    state = init_train_state(cfg, params["trainable"])
    old = set_matvec_backend(backend)
    try:
        step = jax.jit(make_train_step(gd, cfg))

        def loss(tr):
            return float(loss_fn(tr, params["fixed"], gd, win.inputs, win.targets, jax.random.key(0), "teacher", 0.0, 1))
        before, checkpoints = loss(state.trainable), []
        for i in range(cfg.optimiser.steps):
            state, _ = step(state, params["fixed"], win.inputs, win.targets)
            if (i + 1) % 10 == 0:
                checkpoints.append(loss(state.trainable))
    finally:
        set_matvec_backend(old)
    assert before == pytest.approx(4.09e-3, rel=0.05)  # reference: this reservoir's ESN fit
    assert min(checkpoints) < 0.97 * before, (before, checkpoints)  # measured 0.953x (gather), 0.956x (native)


def test_fit_esn_readout_leaves_params_and_earlier_fits_untouched():
    # Regression: nnx.merge without copy=True shares Variables, so fitting λ = 1e-2
    # after λ = 1e-4 rewrote the first result (the λ search then fine-tuned the wrong readout).
    from esl_mjx.data import lasa
    from esl_mjx.learn.pipeline import fit_esn_readout
    from esl_mjx.data.windows import fit_normaliser, normalise
    data = lasa.load("Sshape")
    norm = fit_normaliser(data.pos)
    cfg = RunConfig(model="esl", **dict(TINY, reservoir=ReservoirConfig(n_nodes=200, connectivity=0.05), **WARM))
    win = cfg.windows(normalise(jnp.asarray(data.pos, jnp.float32), norm))
    _, params, gd = init_policy(cfg, norm)
    before = [np.array(a) for a in jax.tree.leaves(params["trainable"])]
    first = fit_esn_readout(dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=1e-4)), gd, params,
                            win.inputs, win.targets)
    w_first = np.array(nnx.merge(gd, first, params["fixed"]).readout.linear.kernel[...])
    second = fit_esn_readout(dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=1e-2)), gd, params,
                             win.inputs, win.targets)
    w_second = np.array(nnx.merge(gd, second, params["fixed"]).readout.linear.kernel[...])
    assert np.abs(w_first - w_second).max() > 1e-3  # different λ, different readouts
    np.testing.assert_array_equal(np.array(nnx.merge(gd, first, params["fixed"]).readout.linear.kernel[...]), w_first)
    for a, b in zip(before, jax.tree.leaves(params["trainable"])):
        np.testing.assert_array_equal(a, np.asarray(b))


def test_rollout_loss_gradient_matches_finite_differences():
    # feedback="rollout": BPTT through the fed-back points; a central difference along a random
    # direction of the trainable parameters agrees with jax.grad (float64 would be tighter;
    # float32 central differences at eps 1e-3 agree to ~1e-2 relative).
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser, normalise
    data = lasa.load("Sshape")
    norm = fit_normaliser(data.pos)
    cfg = RunConfig(model="esl", **dict(TINY, reservoir=ReservoirConfig(n_nodes=100, connectivity=0.1)),
                    data=DataConfig(window_stride=48, n_windows=6))
    win = cfg.windows(normalise(jnp.asarray(data.pos[:2], jnp.float32), norm))
    _, params, gd = init_policy(cfg, norm)
    tr, fx = params["trainable"], params["fixed"]

    def f(t, fb):
        return loss_fn(t, fx, gd, win.inputs, win.targets, jax.random.key(0), fb, 0.0)
    leaves, tdef = jax.tree.flatten(tr)
    keys = jax.random.split(jax.random.key(1), len(leaves))
    v = jax.tree.unflatten(tdef, [jax.random.normal(k, a.shape) for k, a in zip(keys, leaves)])
    for fb in ("rollout", "closed"):
        ad = grad_along(jax.grad(f)(tr, fb), v)
        fd = directional(lambda t: f(t, fb), tr, v, 1e-3)
        if fb == "rollout":
            assert ad == pytest.approx(fd, rel=2e-2, abs=1e-4), (ad, fd)
            g_rollout = ad
        else:  # the gradient stopped at the feedback is a different (truncated) gradient
            assert abs(ad - g_rollout) > 1e-3 * abs(g_rollout), (ad, g_rollout)
