"""Variable projection (esl_mjx.learn.inner_folds): the solve against float64 NumPy, the loss against a
Python loop of per-fold NumPy fits and stepped cells, its gradient against central differences, and the
pipeline's projected checkpoints."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from esl_mjx.data.windows import WINDOW, make_windows
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import (BpttConfig, DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig,
                                  ReservoirConfig, RunConfig)
from esl_mjx.learn.inner_folds import dual_ridge, inner_fold_loss
from esl_mjx.learn.policies import build_model
from esl_mjx.models.esn import harvest_states, ridge
from esl_mjx.models.policy import split_model

TINY = RunConfig(model="esl", hidden=8, readout=ReadoutConfig(kind="linear+mlp", warm_start=True),
                 reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1, spectral_radius=0.9, leak=0.75,
                                           input_scale=2.0))
# The pipeline runs below: three BPTT steps of the inner-fold objective on fold 2, scored lightly.
PIPELINE = dict(shape="Sshape", protocol="heldout", fold=2, checkpoint_every=2,
                readout=ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=1.0),
                evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=()))


def _setup(seed=0):
    cfg = dataclasses.replace(TINY, seed=seed)
    model = build_model(cfg)
    rng = np.random.default_rng(seed)
    for layer in model.embed.mlp.layers:  # f_θ switched on (its last layer is zero at init)
        layer.kernel[...] = jnp.asarray(rng.normal(size=layer.kernel.shape) * 0.3, jnp.float32)
    graphdef, trainable, fixed = split_model(model)
    t = np.linspace(0, 1, 300)[None, :, None]
    demos = jnp.asarray(np.concatenate([np.sin(3 * t + p) for p in (0.0, 0.5)], -1) * np.array([1.0, 0.8, 1.2])[:, None, None]
                        + rng.normal(size=(3, 1, 2)) * 0.05, jnp.float32)  # 3 demos (3, 300, 2)
    return graphdef, trainable, fixed, make_windows(demos, WINDOW, stride=48, n_windows=5)


def test_dual_ridge_matches_float64_numpy_on_correlated_states():
    """tanh-bounded, strongly correlated features at the λ range the warm start picks (0.1-1000)."""
    rng = np.random.default_rng(0)
    x = np.tanh(rng.normal(size=(40, 5)) @ rng.normal(size=(5, 200)) + 0.1 * rng.normal(size=(40, 200)))
    y = rng.normal(size=(40, 4))
    for lam in (0.1, 10.0):
        w, b = dual_ridge(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), lam)
        w64, b64 = ridge(x, y, lam)
        np.testing.assert_allclose(x @ np.asarray(w) + np.asarray(b), x @ w64 + b64, atol=1e-4)
        assert np.abs(x @ w64 + b64).max() > 0.1  # a fit that predicts something


def _loop_drawings(graphdef, trainable, fixed, win, lam):
    """Without noise, by a loop: per fold a float64 NumPy fit on the others' states, the cell stepped;
    each demo's drawn chunks (D, W, chunk, d)."""
    model = nnx.merge(graphdef, trainable, fixed)
    xs = np.asarray(harvest_states(model, win.inputs), np.float64)  # (D, W, N)
    ys = np.asarray(win.targets, np.float64).reshape(*xs.shape[:2], -1)
    d = xs.shape[0]
    out = []
    for j in range(d):
        keep = [i for i in range(d) if i != j]
        w, b = ridge(np.concatenate([xs[i] for i in keep]), np.concatenate([ys[i] for i in keep]), lam)
        x, u, chunks = model.initialize_carry(), win.inputs[j, 0], []
        for i in range(xs.shape[1]):
            x, _ = model(x, u)
            chunks.append((np.asarray(x, np.float64) @ w + b).reshape(win.targets.shape[2:]))
            u = jnp.asarray(chunks[-1][-1], jnp.float32)
        out.append(np.stack(chunks))
    return np.stack(out)


def _loop_loss(graphdef, trainable, fixed, win, lam):
    drawn = _loop_drawings(graphdef, trainable, fixed, win, lam)
    return float(np.mean(np.sum((drawn - np.asarray(win.targets, np.float64)) ** 2, -1)))


def test_loss_matches_a_loop_of_numpy_fits_and_stepped_cells():
    graphdef, trainable, fixed, win = _setup()
    for copies in (0, 3):  # noise 0: the copies repeat the demos (the fit is the same up to λ's weight)
        got = float(inner_fold_loss(trainable, fixed, graphdef, win.inputs, win.targets, jax.random.key(0),
                                    lam=0.1 * (copies + 1), noise=0.0, copies=copies))
        want = _loop_loss(graphdef, trainable, fixed, win, 0.1)
        assert got == pytest.approx(want, rel=2e-3), copies


def test_gradient_matches_central_differences_and_reaches_only_f_theta():
    graphdef, trainable, fixed, win = _setup(1)
    key = jax.random.key(0)

    def loss(tr):
        return inner_fold_loss(tr, fixed, graphdef, win.inputs, win.targets, key, lam=0.05, noise=0.02, copies=2)
    grads = jax.grad(loss)(trainable)
    g_read = jax.tree.leaves(grads["readout"])
    assert all(float(jnp.abs(g).max()) == 0.0 for g in g_read)  # the linear path is solved, not learnt
    rng = np.random.default_rng(2)
    direction = jax.tree_util.tree_map_with_path(  # along f_θ only
        lambda path, a: jnp.asarray(rng.normal(size=a.shape) * (path[0].key == "embed"), a.dtype), trainable)
    analytic = sum(float(jnp.vdot(g, v)) for g, v in zip(jax.tree.leaves(grads), jax.tree.leaves(direction)))
    eps = 3e-3
    plus = loss(jax.tree.map(lambda a, v: a + eps * v, trainable, direction))
    minus = loss(jax.tree.map(lambda a, v: a - eps * v, trainable, direction))
    numeric = float(plus - minus) / (2 * eps)
    assert abs(analytic) > 1e-4  # a direction the loss moves along
    assert analytic == pytest.approx(numeric, rel=3e-2)


def test_objective_is_validated():
    with pytest.raises(InvalidConfigError, match="objective"):
        RunConfig(bptt=BpttConfig(objective="chunks"))
    with pytest.raises(InvalidConfigError, match="warm_start"):
        RunConfig(model="esl", bptt=BpttConfig(objective="inner_folds"))


def test_pipeline_saves_the_projection_of_its_trained_drive(tmp_path):
    from esl_mjx.learn.run_dir import load_policy
    from esl_mjx.learn.pipeline import fit_esn_readout, train_and_evaluate
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser, normalise

    cfg = dataclasses.replace(
        TINY, **PIPELINE, data=DataConfig(input_noise=0.02, noise_from_window=1, window_stride=48, n_windows=21),
        bptt=BpttConfig(objective="inner_folds"),
        optimiser=OptimiserConfig(steps=3, warmup_steps=1, decay_steps=2, lr_init=1e-3, lr_peak=1e-2, lr_end=1e-3,
                                  module_lr=(("readout", 0.0),)))
    m = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    assert m["bptt"]["objective"] == "inner_folds" and m["bptt"]["steps"] == 3
    assert m["warm_start_heldout_frechet"] > 0 and m["frechet_mean"] != m["warm_start_heldout_frechet"]
    _, params, saved_cfg = load_policy(tmp_path / "run")
    assert saved_cfg == cfg
    pos = lasa.load("Sshape").pos[[0, 1, 3, 4, 5, 6]]
    norm = fit_normaliser(pos)
    win = cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    _, fresh, graphdef = init_policy(cfg, norm)
    tr = params["trainable"]
    assert float(jnp.abs(tr["embed"]["mlp"]["layers"][1]["kernel"][...]).max()) > 0  # f_θ moved from its zero init
    np.testing.assert_array_equal(tr["readout"]["mlp"]["layers"][1]["kernel"][...], 0.0)  # MLP branch frozen
    refit = fit_esn_readout(dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=1.0)), graphdef,
                            {**fresh, "trainable": tr}, win.inputs, win.targets)
    np.testing.assert_allclose(tr["readout"]["linear"]["kernel"][...], refit["readout"]["linear"]["kernel"][...],
                               atol=1e-6)


def test_step_selection_scores_the_inner_demo_and_keeps_the_best_refitted(tmp_path):
    """Nested early stopping: step 0's score is recomputed here from a ridge fit on the objective's demos
    (demo 6 left out), the kept step is the argmin of the history, the saved model is that candidate's
    f_θ with its linear path refitted on all 6 training demos, and a rerun of the finished run changes nothing."""
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser, normalise
    from esl_mjx.learn.run_dir import load_policy
    from esl_mjx.learn.evaluation import evaluate
    from esl_mjx.learn.pipeline import fit_esn_readout, train_and_evaluate
    from esl_mjx.learn.policies import init_policy

    cfg = dataclasses.replace(
        TINY, **PIPELINE, data=DataConfig(window_stride=48, n_windows=21),
        bptt=BpttConfig(objective="inner_folds", selection="inner_demo"),
        optimiser=OptimiserConfig(steps=3, warmup_steps=1, decay_steps=2, lr_init=1e-3, lr_peak=3e-2, lr_end=1e-3,
                                  module_lr=(("readout", 0.0),)))
    m = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    sel = m["bptt"]["selection"]
    assert sel["validation_demo"] == 6 and [h[0] for h in sel["history"]] == [0, 2, 3]
    assert sel["best_step"] == min(sel["history"], key=lambda h: h[1])[0] == m["steps"]

    data = lasa.load("Sshape")
    pos = data.pos[[0, 1, 3, 4, 5, 6]]
    norm = fit_normaliser(pos)
    policy, fresh, graphdef = init_policy(cfg, norm)
    rest = cfg.windows(normalise(jnp.asarray(pos[:-1], jnp.float32), norm))
    tr0 = fit_esn_readout(cfg, graphdef, fresh, rest.inputs, rest.targets)  # f_θ is 0 at step 0
    r0, _ = evaluate(policy, {**fresh, "trainable": tr0}, pos[-1:], data.dt, noise_scales=(), latency_repeats=1)
    assert sel["history"][0][1] == pytest.approx(r0["frechet_mean"], rel=1e-4)
    assert len({round(h[1], 6) for h in sel["history"]}) == 3  # BPTT moved the candidates

    _, params, _ = load_policy(tmp_path / "run")
    tr = params["trainable"]
    every = cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    refit = fit_esn_readout(cfg, graphdef, {**fresh, "trainable": tr}, every.inputs, every.targets)
    np.testing.assert_allclose(tr["readout"]["linear"]["kernel"][...], refit["readout"]["linear"]["kernel"][...],
                               atol=1e-6)
    again = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    assert again["frechet_mean"] == m["frechet_mean"] and again["bptt"]["selection"] == sel

    # Interrupted right after candidate 2 was recorded, before its checkpoint: the rerun resumes from
    # step 0's checkpoint, drops the orphan record, and ends where the uninterrupted run did.
    from esl_mjx.learn import step_selection

    original = step_selection.StepSelection.consider

    def consider_then_die(self, step, *a):
        original(self, step, *a)
        if step == 2:
            raise KeyboardInterrupt
    step_selection.StepSelection.consider = consider_then_die
    try:
        with pytest.raises(KeyboardInterrupt):
            train_and_evaluate(cfg, tmp_path / "cut", progress=False)
    finally:
        step_selection.StepSelection.consider = original
    assert [h[0] for h in json.loads((tmp_path / "cut" / step_selection.RECORD).read_text())["history"]] == [0, 2]
    resumed = train_and_evaluate(cfg, tmp_path / "cut", progress=False)
    assert resumed["frechet_mean"] == m["frechet_mean"] and resumed["bptt"]["selection"] == sel


def test_step_selection_needs_the_inner_fold_objective():
    with pytest.raises(InvalidConfigError, match="selection='inner_demo': 'inner_demo' needs objective"):
        RunConfig(bptt=BpttConfig(selection="inner_demo"))
    with pytest.raises(InvalidConfigError, match="selection='best'"):
        RunConfig(bptt=BpttConfig(selection="best"))


def test_fold_mean_keeps_each_folds_step_selection():
    from esl_mjx.learn.pipeline import fold_mean

    def fold(k, best):
        sel = {"validation_demo": 6, "history": [[0, 3.0], [10, 2.0 + k]], "best_step": best}
        return {"model": "esl", "shape": "Sshape", "seed": 0, "protocol": "heldout", "device": "cpu", "n_queries": 21,
                "points": 1009, "fold": k, "frechet_mean": 2.0 + k, "latency_ms": 1.0, "train_seconds": 5.0,
                "steps": best, "clipped_steps": 0, "bptt": {"objective": "inner_folds", "steps": best, "selection": sel}}
    m = fold_mean([fold(0, 10), fold(1, 0)])
    assert m["frechet_mean"] == 2.5 and "selection" not in m["bptt"]
    assert [s["best_step"] for s in m["bptt"]["selection_per_fold"]] == [10, 0]
