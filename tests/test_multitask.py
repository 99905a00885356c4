"""Multi-task architecture: attention vs NumPy, ResNet shapes, zero conditioner = plain ESL, reservoir scan
vs a dense NumPy loop, the config (composed RunConfig, flat layout of older runs)."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from esl_mjx.data import lasa
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.attention import AttentionBlock
from esl_mjx.errors import InvalidConfigError, UnknownShapeError
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.models import reservoir as R
from esl_mjx.models.esl import EchoStateLayer
from esl_mjx.models.esn import ZeroEmbedding
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.models.reservoir import build_reservoir, ell_to_dense
from esl_mjx.multitask.resnet import ResNet
from train.configs import multitask as mtc
from train.configs.multitask import default_config

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

SMALL = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
SMALL_RUN = dict(hidden=8, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))


def small(model: str, shapes: tuple[str, ...]) -> MultiTaskConfig:
    return MultiTaskConfig(shapes=shapes, run=RunConfig(model=model, **SMALL_RUN), **SMALL)


def _ln(x, scale, bias, eps=1e-6):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + eps) * scale + bias


def test_attention_block_matches_numpy():
    blk = AttentionBlock(8, 2, rngs=nnx.Rngs(3))
    x = np.random.default_rng(0).normal(size=(3, 2, 8)).astype(np.float32)
    p = jax.tree.map(np.asarray, nnx.state(blk, nnx.Param).to_pure_dict())
    h = _ln(x, p["ln1"]["scale"], p["ln1"]["bias"])
    q, k, v = (np.einsum("btd,dhe->bthe", h, p["attn"][n]["kernel"]) + p["attn"][n]["bias"]
               for n in ("query", "key", "value"))
    logits = np.einsum("bqhe,bkhe->bhqk", q, k) / np.sqrt(q.shape[-1])
    w = np.exp(logits - logits.max(-1, keepdims=True))
    w /= w.sum(-1, keepdims=True)
    att = np.einsum("bhqk,bkhe->bqhe", w, v)
    y = x + np.einsum("bqhe,hed->bqd", att, p["attn"]["out"]["kernel"]) + p["attn"]["out"]["bias"]
    h2 = _ln(y, p["ln2"]["scale"], p["ln2"]["bias"]) @ p["fc1"]["kernel"] + p["fc1"]["bias"]
    gelu = np.asarray(jax.nn.gelu(jnp.asarray(h2)))
    ref = y + gelu @ p["fc2"]["kernel"] + p["fc2"]["bias"]
    np.testing.assert_allclose(np.asarray(blk(jnp.asarray(x))), ref, atol=1e-5)


def test_resnet_embeds_each_image_independently():
    net = ResNet(1, (4, 8), 6, rngs=nnx.Rngs(0))
    imgs = jax.random.uniform(jax.random.key(1), (3, 16, 16, 1))
    out = net(imgs)
    assert out.shape == (3, 6)
    np.testing.assert_allclose(net(imgs[1:2])[0], out[1], atol=1e-5)
    assert float(jnp.abs(out[0] - out[2]).max()) > 1e-4  # different images, different tokens


def test_zero_conditioner_step_equals_plain_esl_step():
    cfg = small("esl", ("C", "L"))
    model = mt.build_multitask_model(cfg)
    model.embed.out.kernel[...] = jnp.zeros_like(model.embed.out.kernel[...])
    model.embed.out.bias[...] = jnp.zeros_like(model.embed.out.bias[...])
    res = model.reservoir()
    plain = EchoStateLayer(res, ZeroEmbedding(64), model.readout)
    x = 0.1 * jax.random.normal(jax.random.key(0), (2, 3, 64))
    u = jax.random.normal(jax.random.key(1), (2, 3, 2))
    task = mt.task_inputs("esl", model, jax.random.uniform(jax.random.key(2), (2, 16, 16, 1)))
    (xa, ya), (xb, yb) = model(x, u, task), plain(x, u)
    np.testing.assert_allclose(xa, xb, atol=1e-6)
    np.testing.assert_allclose(ya, yb, atol=1e-6)
    w = np.asarray(ell_to_dense(res.w))  # and the paper's Eqn. 4 by hand
    ref = 0.75 * np.asarray(x) + 0.25 * np.tanh(np.asarray(u) @ np.asarray(res.w_in).T + np.asarray(x) @ w.T)
    np.testing.assert_allclose(xa, ref, atol=1e-5)


def _dense_scan(res, drive, cut: bool):
    """The paper's Eqn. 4 with the dense matrix, one Python step at a time; ``cut``: no gradient
    through ``W x(t-1)`` (what :func:`reservoir_scan` differentiates)."""
    w, a = ell_to_dense(res.w), res.leak
    x, xs = jnp.zeros(drive.shape[1:]), []
    for d in drive:
        wx = (jax.lax.stop_gradient(x) if cut else x) @ w.T
        x = (1 - a) * x + a * jnp.tanh(d + wx)
        xs.append(x)
    return jnp.stack(xs)


def test_reservoir_scan_matches_dense_loop_and_cuts_only_the_w_gradient():
    res = build_reservoir(0, 200, 0.05)
    drive = 0.5 * jax.random.normal(jax.random.key(0), (20, 3, 200))
    with jax.default_matmul_precision("highest"):
        ref = _dense_scan(res, drive, cut=False)
    np.testing.assert_allclose(mtt.reservoir_scan(res, drive), ref, atol=1e-5)
    target = jax.random.normal(jax.random.key(1), (20, 3, 200))
    g_fast = jax.grad(lambda d: jnp.sum(mtt.reservoir_scan(res, d) * target))(drive)
    with jax.default_matmul_precision("highest"):
        g_exact = jax.grad(lambda d: jnp.sum(_dense_scan(res, d, cut=False) * target))(drive)
        g_cut = jax.grad(lambda d: jnp.sum(_dense_scan(res, d, cut=True) * target))(drive)
    np.testing.assert_allclose(g_fast, g_cut, atol=1e-5)  # the gradient it means to compute
    cos = float(jnp.sum(g_fast * g_exact) / jnp.linalg.norm(g_fast) / jnp.linalg.norm(g_exact))
    assert 0.99 < cos < 1.0 - 1e-7  # close, and not the exact gradient (the W path is cut)
    # a reservoir of large αS (the single-task ESL's 0.95 · 0.75) is not cut: there the cut gradient is far off
    big = build_reservoir(0, 200, 0.05, spectral_radius=0.95, leak=0.75, input_scale=2.0)
    g_big = jax.grad(lambda d: jnp.sum(mtt.reservoir_scan(big, d, cut=False) * target))(drive)
    with jax.default_matmul_precision("highest"):
        np.testing.assert_allclose(mtt.reservoir_scan(big, drive, cut=False), _dense_scan(big, drive, cut=False),
                                   atol=1e-5)
        g_big_exact = jax.grad(lambda d: jnp.sum(_dense_scan(big, d, cut=False) * target))(drive)
        g_big_cut = jax.grad(lambda d: jnp.sum(_dense_scan(big, d, cut=True) * target))(drive)
    np.testing.assert_allclose(g_big, g_big_exact, rtol=1e-4, atol=1e-5)
    cos_big = float(jnp.sum(g_big_cut * g_big_exact) / jnp.linalg.norm(g_big_cut) / jnp.linalg.norm(g_big_exact))
    assert cos_big < 0.99  # what the cut would lose here
    run = RunConfig()
    longer = dataclasses.replace(run, reservoir=dataclasses.replace(run.reservoir, spectral_radius=0.95, leak=0.75))
    assert mtt.cuts_w_gradient(run) and not mtt.cuts_w_gradient(longer)


@pytest.mark.skipif(not R.runnable_backends()[0] == "native", reason="native kernel not buildable here")
def test_reservoir_scan_uses_the_chosen_matvec_kernel():
    """One reservoir step for every path: the scan goes through ``ell_matvec``'s backend choice."""
    res = build_reservoir(0, 200, 0.05)
    drive = 0.5 * jax.random.normal(jax.random.key(0), (20, 3, 200))
    old = R.set_matvec_backend("native")
    try:
        jaxpr = str(jax.make_jaxpr(lambda d: mtt.reservoir_scan(res, d))(drive))
        native = mtt.reservoir_scan(res, drive)
        R.set_matvec_backend("gather")
        gather = mtt.reservoir_scan(res, drive)
    finally:
        R.set_matvec_backend(old)
    assert "ffi_call" in jaxpr
    np.testing.assert_allclose(native, gather, atol=1e-5)


@pytest.mark.parametrize("model", ["esl", "ff", "ff_ens", "esn"])
def test_policy_draws_all_shapes_at_once(model):
    cfg = small(model, ("C", "L", "S"))
    g, tr, fx = mt.init_multitask(cfg)
    policy = mt.make_multitask_policy(cfg, g)
    imgs = jax.random.uniform(jax.random.key(0), (3, 16, 16, 1))
    from esl_mjx.multitask.evaluation import make_params
    from esl_mjx.data.windows import Normaliser
    params = make_params(model, g, tr, fx, Normaliser(jnp.zeros(2), jnp.ones(())), imgs)
    carry = policy.init_carry(params, (3, 7))
    carry, chunk = policy.policy_step(params, carry, jnp.zeros((3, 7, 2)))
    assert chunk.shape == (3, 7, 48, 2)
    # The task changes the prediction (the unfitted ESN's readout is zero: its state then).
    out = jax.tree.leaves(carry)[0] if model == "esn" else chunk
    assert float(jnp.abs(out[0] - out[1]).max()) > 1e-6


def test_config_errors():
    with pytest.raises(UnknownShapeError, match="Q"):
        MultiTaskConfig(shapes=("S", "Q"))
    with pytest.raises(InvalidConfigError, match="repeats"):
        MultiTaskConfig(shapes=("S", "Sshape"))
    with pytest.raises(InvalidConfigError, match="d_model"):
        MultiTaskConfig(d_model=10, heads=4)
    with pytest.raises(InvalidConfigError, match="must be a RunConfig"):
        MultiTaskConfig(run={"model": "ff"})
    with pytest.raises(InvalidConfigError, match="latency_repeats=0"):
        MultiTaskConfig(run=RunConfig(evaluation=EvaluationConfig(latency_repeats=0)))


def test_config_round_trips_and_refuses_unknown_keys():
    cfg = small("ff", ("C", "L"))
    d = json.loads(json.dumps(cfg.to_dict()))  # as config.json holds it
    assert d["run"]["reservoir"]["n_nodes"] == 64 and "n_nodes" not in d and "n_nodes" not in d["run"]
    assert MultiTaskConfig.from_dict(d) == cfg
    with pytest.raises(InvalidConfigError, match="unknown config keys.*'bogus'"):
        MultiTaskConfig.from_dict({**d, "bogus": 1})
    with pytest.raises(InvalidConfigError, match="unknown config keys.*'bogus'"):
        MultiTaskConfig.from_dict({**d, "run": {**d["run"], "bogus": 1}})


def test_flat_config_of_older_runs_reads_as_the_run_it_described():
    """The layout before ``run`` was nested: RunConfig fields flat, others in ``overrides``, and a
    run shorter than 2010 steps decaying over the steps after the warmup."""
    flat = {"model": "esl", "shapes": ["CShape", "LShape"], "seed": 1, "steps": 100, "hidden": 8, "ridge": 1e-3,
            "d_model": 16, "heads": 2, "demos_per_step": 7, "overrides": [["n_nodes", 64], ["lr_peak", 1e-6]]}
    cfg = MultiTaskConfig.from_dict(flat)
    assert (cfg.d_model, cfg.heads, cfg.demos_per_step, cfg.shapes) == (16, 2, 7, ("CShape", "LShape"))
    assert cfg.run == RunConfig(model="esl", shape="CShape", seed=1, hidden=8,
                                optimiser=OptimiserConfig(steps=100, decay_steps=90, lr_peak=1e-6),
                                readout=ReadoutConfig(ridge=1e-3), reservoir=ReservoirConfig(n_nodes=64),
                                evaluation=EvaluationConfig(latency_repeats=20))
    assert MultiTaskConfig.from_dict({"steps": 2010}).run.optimiser.decay_steps == 2000
    with pytest.raises(InvalidConfigError, match="unknown config keys.*'bogus'"):
        MultiTaskConfig.from_dict({**flat, "overrides": [["bogus", 1]]})


def test_default_configs():
    """train/configs/multitask.py: TRAINING_DATA for every model, the ESL's warm start, the schedule
    of a shorter run (values of the flat config these replace: docs/results/multitask.md)."""
    for model in ("esl", "esn", "ff", "ff_ens"):
        run = default_config(model, "C,L").run
        data = run.data
        assert (data.window_stride, data.n_windows, data.input_noise, data.noise_from_window) == (48, 21, 0.02, 1)
        assert (run.evaluation.latency_repeats, default_config(model).demos_per_step) == (20, 7)
    # the multi-task ESL: random conditioner kept, ridge warm start (λ by inner folds), then BPTT with the
    # linear path frozen, its peak rate and steps (<= 600) chosen on a validation demo
    d = default_config("esl")
    opt, readout = d.run.optimiser, d.run.readout
    assert (d.zero_conditioner, readout.warm_start, opt.steps, opt.lr_peak) == (False, True, 600, 1e-3)
    assert (readout.warm_ridges, readout.ridge_selection) == (mtc.ESL_RIDGES, "inner_folds") and 1e-3 in mtc.ESL_RIDGES
    assert (opt.module_lr, d.bptt_lrs, d.val_every, opt.decay_steps) == ((("readout.linear", 0.0),),
                                                                         mtc.BPTT_LRS, 100, 590)
    ws = default_config("esl", steps=0)  # the warm start alone: nothing to choose but λ
    assert (ws.run.optimiser.steps, ws.bptt_lrs, ws.run.readout.warm_ridges) == (0, (), mtc.ESL_RIDGES)
    assert default_config("esn").run.readout.warm_ridges == mtc.ESN_RIDGES
    assert default_config("ff").run.readout.warm_ridges == ()
    # the ridge fits choose the reservoir with λ: the paper's App. C values or the single-task ESL's
    assert d.reservoir_grid == default_config("esn").reservoir_grid == ((0.2, 0.25, 0.1), (0.95, 0.75, 2.0))
    assert default_config("ff").reservoir_grid == default_config("ff_ens").reservoir_grid == ()
    assert (d.run.readout.kind, d.shapes, d.run.shape) == ("linear+mlp", lasa.PAPER_SHAPES, "CShape")
    ff = default_config("ff", "S", 3, heldout=False)
    assert (ff.run.optimiser.steps, ff.run.optimiser.decay_steps, ff.run.seed, ff.heldout,
            ff.zero_conditioner) == (2010, 2000, 3, False, True)
    assert default_config("ff", steps=100).run.optimiser.decay_steps == 90
    assert default_config("esl", steps=30).run.optimiser.decay_steps == 20


def test_warm_started_multitask_esl_is_the_task_blind_esn():
    from esl_mjx.models import esn
    base = default_config("esl", "C,L", 0, heldout=False)
    run = dataclasses.replace(base.run, hidden=8, reservoir=dataclasses.replace(base.run.reservoir, n_nodes=120,
                                                                                connectivity=0.1))
    cfg = dataclasses.replace(base, zero_conditioner=True, **SMALL, run=run)
    windows = cfg.run.data
    assert (windows.window_stride, windows.n_windows, windows.noise_from_window, cfg.run.readout.kind) == (
        48, 21, 1, "linear+mlp")
    data = mtt.prepare_data(cfg)
    assert data.inputs.shape == (2, 7, 21, 2)
    g, tr, fx = mt.init_multitask(cfg)
    model = nnx.merge(g, tr, fx)
    task = mt.task_inputs("esl", model, data.images)[:, None]
    assert float(jnp.abs(model.embed(data.inputs, task)).max()) == 0.0  # conditioner off at init
    mtt.warm_start_esl(model, data, 1e-4)  # noise-free: one ridge fit on the 2 x 7 x 21 windows
    got = mtt.chunks_teacher_forced(model, "esl", data.inputs, data.images)
    # reference: the single-task ESN on the same reservoir, fitted by esn.fit_readout on the same windows
    ref_layer = esn.build_esn(model.reservoir(), 48, 2)
    u, y = data.inputs.reshape(14, 21, 2), data.targets.reshape(14, 21, 48, 2)
    esn.fit_readout(ref_layer, u, y, 1e-4)
    ref = esn.harvest_states(ref_layer, u)
    ref = ref_layer.readout(ref).reshape(got.shape)
    np.testing.assert_allclose(got, ref, atol=1e-4)
    assert float(jnp.mean((got - data.targets) ** 2)) < 0.05
