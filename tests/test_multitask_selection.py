"""The multi-task run's choices on its training demos alone: the ridge λ by inner leave-one-demo-out
(against a plain loop of refits), the reservoir values with it (against one λ selection per candidate
built by hand, and the run at the winner against the same run without a grid), the inner folds built
like outer ones, the BPTT recipe's schedule, and each fold's choices kept by the 7-fold mean (the
fine-tune itself: test_multitask_finetune.py).

References: :func:`esl_mjx.models.esn.ridge` per λ for the shared-Gram ridge path; for the selection a
loop that rebuilds each inner fold from the demos (normaliser of the run, images of the demos kept) and
refits by :func:`warm_start_esl` / :func:`fit_esn`, the functions the run itself uses at one λ.
"""

import dataclasses
import json

import jax
import numpy as np
import pytest
from flax import nnx

from esl_mjx.data import character_image
from esl_mjx.data.windows import normalise
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                  RunConfig)
from esl_mjx.learn.protocol import split
from esl_mjx.models.esn import ridge, ridge_path
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import evaluate_drawings, make_params
from esl_mjx.multitask import pipeline
from esl_mjx.multitask.pipeline import fold_mean, train_and_evaluate
from esl_mjx.multitask.recipe_selection import scaled_run, select_recipe
from esl_mjx.multitask.reservoir_selection import RESERVOIR_KEYS, select_reservoir
from esl_mjx.multitask.ridge_selection import inner_data, select_ridge
from esl_mjx.run.stage_memo import StageMemo

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
TINY_RUN = dict(hidden=8, protocol="heldout", fold=2, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1),
                evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=(2.0,),
                                            start_angles=2, push_radii=(5.0,), push_angles=2))
GRID = (1e-4, 1e-1, 1e2)
LINEAR = ("readout", "linear")


def readout(model: str, **kw) -> ReadoutConfig:
    """The readout of ``model``'s tiny run (the ESL's warm-started) with ``kw`` changed."""
    return ReadoutConfig(**(dict(kind="linear+mlp", warm_start=True) if model == "esl" else {}), **kw)


def tiny(model: str = "esl", bptt_lrs=(), shapes=("C", "L"), **run) -> MultiTaskConfig:
    """``run``: RunConfig fields (or parts) over :data:`TINY_RUN` and the model's :func:`readout`."""
    single = RunConfig(model=model, **{**TINY_RUN, "readout": readout(model), **run})
    return MultiTaskConfig(shapes=shapes, run=single, demos_per_step=6, zero_conditioner=False, bptt_lrs=bptt_lrs,
                           val_every=2, **TINY)


def _quiet(*_):
    pass


def _data(cfg):
    return mtt.prepare_data(cfg, train_idx=split(cfg.run.protocol, cfg.run.fold)[0])


@pytest.mark.parametrize("rows", [40, 200])  # dual (rows < N + 1) and primal normal equations
def test_ridge_path_is_ridge_at_every_lambda(rows):
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(rows, 60)).astype(np.float32), rng.normal(size=(rows, 4)).astype(np.float32)
    for lam, (w, b) in zip(GRID, ridge_path(x, y, GRID)):
        w_ref, b_ref = ridge(x, y, lam)
        np.testing.assert_allclose(w, w_ref, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(b, b_ref, rtol=1e-8, atol=1e-10)
    with pytest.raises(InvalidConfigError, match="ridge penalties"):
        ridge_path(x, y, (1.0, -1.0))


def test_inner_fold_is_built_like_an_outer_one():
    cfg = tiny()
    data = _data(cfg)
    sub = inner_data(cfg, data, 4)
    keep = [0, 1, 2, 3, 5]
    np.testing.assert_array_equal(sub.train_ids, data.train_ids[:, keep])  # demos 0, 1, 3, 4, 6 of fold 2
    np.testing.assert_array_equal(sub.inputs, data.inputs[:, keep])
    left = mtt.training_demos(sub)
    for i in range(2):  # the image of the demos fitted, without the one set aside
        np.testing.assert_array_equal(sub.images[i, ..., 0], character_image.rasterise(left[i].reshape(-1, 2), 16))
    assert not np.array_equal(sub.images, data.images) and sub.norm is data.norm
    with pytest.raises(InvalidConfigError, match="inner fold 6"):
        inner_data(cfg, data, 6)


@pytest.mark.parametrize("model", ["esl", pytest.param("esn", marks=pytest.mark.slow)])
def test_inner_fold_selection_picks_the_lambda_of_the_lowest_inner_score(model):
    grid = GRID[::2]
    cfg = tiny(model, shapes=("C",), readout=readout(model, warm_ridges=grid, ridge_selection="inner_folds"))
    data = _data(cfg)
    g, tr, fx = mt.init_multitask(cfg)
    lam, rec = select_ridge(cfg, g, tr, fx, data, log=_quiet)
    # reference: a loop over (λ, left-out demo) that rebuilds the inner fold from the demos and refits
    policy, demos, run = mt.make_multitask_policy(cfg, g), mtt.training_demos(data), cfg.run
    fit = mtt.warm_start_esl if model == "esl" else mtt.fit_esn
    ref = {}
    for l in grid:
        scores = []
        for j in range(6):
            rest = np.delete(demos, j, axis=1)  # (S, 5, T, 2)
            w = run.windows(normalise(rest.reshape(-1, *rest.shape[2:]), data.norm))
            sub = data._replace(inputs=w.inputs.reshape(1, 5, *w.inputs.shape[1:]),
                                targets=w.targets.reshape(1, 5, *w.targets.shape[1:]),
                                images=mtt.demo_images(rest, cfg.image_size))
            m = fit(nnx.merge(g, tr, fx, copy=True), sub, l, run.data.input_noise, run.data.noise_from_window,
                    seed=run.seed)
            params = make_params(model, g, nnx.split(m, nnx.Param, ...)[1], fx, data.norm, sub.images)
            scores.append(float(evaluate_drawings(policy, params, demos[:, j:j + 1], cfg.shapes)["frechet"].mean()))
        ref[l] = scores
        np.testing.assert_allclose(rec["by_ridge"][str(l)]["inner_fold_frechet"], scores, rtol=2e-3, atol=1e-3)
        assert rec["by_ridge"][str(l)]["score"] == pytest.approx(np.mean(rec["by_ridge"][str(l)]["inner_fold_frechet"]))
    means = {l: rec["by_ridge"][str(l)]["score"] for l in grid}
    assert lam == rec["ridge"] == min(grid, key=means.get) == min(grid, key=lambda l: np.mean(ref[l]))
    assert (rec["selection"], rec["grid"], rec["score"]) == ("inner_folds", list(grid), means[lam])
    assert len(set(means.values())) == 2  # the grid's scores differ: the choice is a real one
    fixed_run = dataclasses.replace(run, readout=dataclasses.replace(run.readout, warm_ridges=()))
    fixed = select_ridge(dataclasses.replace(cfg, run=fixed_run), g, tr, fx, data)
    assert fixed == (run.readout.ridge, {"ridge": run.readout.ridge, "selection": "fixed"})
    with pytest.raises(InvalidConfigError, match="inner_folds"):
        on_fit = dataclasses.replace(run, readout=dataclasses.replace(run.readout, ridge_selection="training_demos"))
        select_ridge(dataclasses.replace(cfg, run=on_fit), g, tr, fx, data)


def test_recipe_rates_scale_the_schedule_and_need_a_trained_model():
    run = tiny().run
    scaled = scaled_run(run, 2 * run.optimiser.lr_peak)
    opt, got = run.optimiser, scaled.optimiser
    assert (got.lr_init, got.lr_peak, got.lr_end) == pytest.approx((2 * opt.lr_init, 2 * opt.lr_peak, 2 * opt.lr_end))
    assert select_recipe(tiny(optimiser=OptimiserConfig(steps=4)), None, 1.0)[1] == {
        "selection": "fixed", "lr_init": opt.lr_init, "lr_peak": opt.lr_peak, "lr_end": opt.lr_end, "steps": 4}
    with pytest.raises(InvalidConfigError, match="bptt_lrs"):
        tiny("esn", bptt_lrs=(1e-3,))
    with pytest.raises(InvalidConfigError, match="bptt_lrs"):
        tiny(bptt_lrs=(0.0,))


def test_fold_mean_keeps_each_folds_choices():
    base = {"model": "esl", "shapes": ["CShape"], "seed": 0, "protocol": "heldout", "device": "cpu", "latency": {},
            "frechet_per_demo": [[1.0]], "latency_ms": 1.0, "train_seconds": 1.0, "total_seconds": 1.0,
            "per_shape": {"CShape": 1.0}, "warm_start_scored_frechet": 2.0}
    folds = [{**base, "fold": k, "frechet_mean": float(k), "ridge": 10.0 ** k, "bptt": {"selection": "inner_val"},
              "ridge_selection": {"selection": "inner_folds"}, "bptt_steps": 100 * k, "steps": 100 * k,
              "lr_peak": 1e-3, "frechet_per_demo": [[float(k)]]} for k in range(2)]
    m = fold_mean(folds)
    assert m["ridge_per_fold"] == [1.0, 10.0] and m["bptt_steps_per_fold"] == [0, 100]
    assert m["bptt_per_fold"] == [{"selection": "inner_val"}] * 2 and m["warm_start_scored_frechet"] == 2.0
    assert m["frechet_mean"] == 0.5 and "bptt" not in m and "ridge" not in m


RESERVOIRS = ((0.2, 0.25, 0.1), (0.9, 0.75, 2.0))


def test_reservoir_and_lambda_are_the_argmin_of_the_inner_score_over_the_whole_grid(tmp_path, monkeypatch):
    """Each candidate's λ selection (cut after 8 of the 12 inner folds and resumed) is the one of a
    config built with those values by hand; the winner is
    the (reservoir, λ) of the lowest inner score; the run trains at it, as the same run without a grid
    at those values does (same warm start, same scores); a rerun reads the choice back."""
    inner = readout("esl", warm_ridges=GRID[::2], ridge_selection="inner_folds")
    cfg = dataclasses.replace(tiny(shapes=("C",), readout=inner, optimiser=OptimiserConfig(steps=0)),
                              reservoir_grid=RESERVOIRS)
    data = _data(cfg)
    with pytest.raises(_Cut):  # cut after 8 of its 12 inner folds: a rerun fits the other 4 only
        select_reservoir(cfg, data, log=_cut_at("ridge selection", 8, []), memo=StageMemo(tmp_path / "memo.json"))
    lines: list[str] = []
    values, lam, rec, res = select_reservoir(cfg, data, log=lines.append, memo=StageMemo(tmp_path / "memo.json"))
    kept = ["(kept)" in x for x in lines if x.startswith("ridge selection")]
    assert kept == [True] * 8 + [False] * 4  # each candidate under its own keys: shared ones would fail below
    by_hand = []
    for s, a, k in RESERVOIRS:
        at = dataclasses.replace(cfg.run.reservoir, spectral_radius=s, leak=a, input_scale=k)
        c = dataclasses.replace(cfg, reservoir_grid=(), run=dataclasses.replace(cfg.run, reservoir=at))
        by_hand.append(select_ridge(c, *mt.init_multitask(c), data, log=_quiet))
    assert [(r["ridge"], r["score"]) for r in res["grid"]] == [(h[0], h[1]["score"]) for h in by_hand]
    best = int(np.argmin([h[1]["score"] for h in by_hand]))
    assert res["chosen"] == best and (lam, rec) == by_hand[best] and res["selection"] == "inner_folds"
    assert values == dict(zip(RESERVOIR_KEYS, RESERVOIRS[best]))
    assert abs(by_hand[0][1]["score"] - by_hand[1][1]["score"]) > 1e-3  # the reservoir changes the fits

    m = train_and_evaluate(cfg, tmp_path / "grid", log=_quiet)
    fixed_run = dataclasses.replace(cfg.run, reservoir=dataclasses.replace(cfg.run.reservoir, **values),
                                    readout=dataclasses.replace(cfg.run.readout, warm_ridges=(), ridge=lam))
    fixed_cfg = dataclasses.replace(cfg, reservoir_grid=(), run=fixed_run)
    ref = train_and_evaluate(fixed_cfg, tmp_path / "fixed", log=_quiet)
    assert m["reservoir"] == values and m["ridge"] == lam and m["reservoir_selection"] == res
    np.testing.assert_allclose(m["frechet_per_demo"], ref["frechet_per_demo"], rtol=1e-5)
    assert m["warm_start_scored_frechet"] == pytest.approx(ref["warm_start_scored_frechet"], rel=1e-5)

    def chosen_again(*_):
        raise AssertionError("a rerun chose again")

    monkeypatch.setattr(pipeline, "select_reservoir", chosen_again)
    again, _ = pipeline.choose(cfg, None, tmp_path / "grid" / pipeline.CHOICES)
    res_again = again.run.reservoir
    assert (res_again.spectral_radius, res_again.leak, res_again.input_scale) == RESERVOIRS[best]
    assert again.reservoir_grid == () and again.run.readout.warm_ridges == () and again.run.readout.ridge == lam


def test_reservoir_grid_is_refused_when_bad():
    ok = dict(readout=readout("esl", warm_ridges=GRID, ridge_selection="inner_folds"))
    for grid, match in (([(0.2, 0.0, 0.1)], "leak"), ([(0.2, 0.25)], "triples"), ([(-1, 0.5, 1)], "spectral radius"),
                        ([(0.2, 0.25, -0.1)], "input scale"), ([(0.2, 0.25, 0.1)] * 2, "twice")):
        with pytest.raises(InvalidConfigError, match=match):
            dataclasses.replace(tiny(**ok), reservoir_grid=grid)
    with pytest.raises(InvalidConfigError, match="warm_ridges"):  # chosen with λ: needs a λ grid
        dataclasses.replace(tiny(), reservoir_grid=RESERVOIRS)
    from_json = dataclasses.replace(tiny(**ok), reservoir_grid=[list(r) for r in RESERVOIRS])
    assert from_json.reservoir_grid == RESERVOIRS



class _Cut(Exception):
    """Stands for a kill: raised by a log line, after the stage it reports was kept."""


def _cut_at(prefix: str, n: int, lines: list):
    def log(line: str):
        lines.append(line)
        if sum(x.startswith(prefix) for x in lines) == n:
            raise _Cut(line)
    return log


def test_an_interrupted_recipe_choice_resumes_at_the_rate_it_was_in(tmp_path):
    """``choose`` cut after the first of its two fine-tunes keeps the warm start's score and that curve
    in ``choices_progress.json``; the rerun reads them back, trains only the second rate, makes the
    choice of one uninterrupted call and removes the file. (The ridge folds:
    test_reservoir_and_lambda_are_the_argmin_of_the_inner_score_over_the_whole_grid.)"""
    cfg = tiny(shapes=("C",), optimiser=OptimiserConfig(steps=2), bptt_lrs=(1e-3, 1e-2))
    data = _data(cfg)
    whole = tmp_path / "whole" / pipeline.CHOICES
    pipeline.choose(cfg, data, whole, log=_quiet)
    path = tmp_path / "cut" / pipeline.CHOICES
    progress = path.with_name("choices_progress.json")
    with pytest.raises(_Cut):
        pipeline.choose(cfg, data, path, log=_cut_at("recipe selection", 1, []))
    assert not path.exists() and sorted(StageMemo(progress).keys()) == ["recipe/lr0.001_steps2", "recipe/warm_start"]
    lines: list[str] = []
    pipeline.choose(cfg, data, path, log=lines.append)
    assert len(lines) == 2 and "(kept)" in lines[0] and "(kept)" not in lines[1]
    rec = json.loads(path.read_text())
    assert rec == json.loads(whole.read_text()) and not progress.exists()
    assert len(set(rec["bptt"]["curves"]["0.01"]["val_frechet"])) > 1  # the rates trained: curves move


def test_two_validation_demos_choose_on_the_mean_of_their_curves(tmp_path):
    """``val_demos=2``: the last demo's curves are those of the one-demo choice (same keys, same
    numbers), the second-to-last's are its own inner fold's (a warm start on the other demos), and the
    recipe is the argmin of their step-by-step mean; a cut after the second demo's first rate resumes there."""
    cfg = tiny(shapes=("C",), optimiser=OptimiserConfig(steps=2), bptt_lrs=(1e-3, 1e-1))
    data = _data(cfg)
    one = select_recipe(cfg, data, 1.0, log=_quiet)[1]
    two_cfg = dataclasses.replace(cfg, val_demos=2)
    memo = tmp_path / "memo.json"
    with pytest.raises(_Cut):
        select_recipe(two_cfg, data, 1.0, log=_cut_at("recipe selection", 3, []), memo=StageMemo(memo))
    assert sorted(StageMemo(memo).keys()) == ["lr0.001_steps2", "lr0.1_steps2", "val4/lr0.001_steps2",
                                              "val4/warm_start", "warm_start"]
    lines: list[str] = []
    run, rec = select_recipe(two_cfg, data, 1.0, log=lines.append, memo=StageMemo(memo))
    assert ["(kept)" in x for x in lines] == [True, True, True, False]
    assert "validation demo 4" in lines[-1] and rec["val_demos"] == [5, 4] and rec["val_demo"] == 5
    assert rec["curves_per_demo"]["5"] == one["curves"]
    other = rec["curves_per_demo"]["4"]
    assert other["0.001"]["val_frechet"][0] != one["curves"]["0.001"]["val_frechet"][0]  # another warm start
    mean = {lr: [(a + b) / 2 for a, b in zip(one["curves"][lr]["val_frechet"], other[lr]["val_frechet"])]
            for lr in one["curves"]}
    assert set(rec["curves"]) == set(mean)
    for lr, c in mean.items():
        assert rec["curves"][lr]["val_frechet"] == pytest.approx(c)
    best = min((v, k, float(lr)) for lr, c in mean.items() for k, v in enumerate(c))
    assert (rec["steps"], run.optimiser.steps) == (best[1] * cfg.val_every, best[1] * cfg.val_every)
    assert best[1] == 0 or rec["lr_peak"] == best[2]
    assert rec["warm_start_val_frechet"] == pytest.approx((mean["0.001"][0]))
    with pytest.raises(InvalidConfigError, match="val_demos=6"):
        dataclasses.replace(cfg, val_demos=6)


def test_score_sensitivity_starts_where_the_recipe_does():
    """The measurement's warm start is the recipe's (same inner fold, same score), its drawing is
    deterministic, a move of 1e-9 changes the score by less than 1e-4, and the frozen linear path
    stays put while the other leaves move."""
    from studies.bptt_recipe.score_sensitivity import perturbed, score_sensitivity

    cfg = tiny(shapes=("C",), optimiser=OptimiserConfig(steps=2, module_lr=(("readout.linear", 0.0),)),
               bptt_lrs=(1e-3,))
    rec = select_recipe(cfg, _data(cfg), 1.0, log=_quiet)[1]
    out = score_sensitivity(cfg, 1.0, (1e-9,), draws=2)
    assert out["warm_start"] == [rec["warm_start_val_frechet"]] * 2 and out["validation_demo"] == rec["val_demo"]
    assert all(abs(s / out["warm_start"][0] - 1) < 1e-4 for s in out["eps"]["1e-09"])
    trainable = mt.init_multitask(cfg)[1]
    moved = perturbed(trainable, 1e-2, jax.random.key(1), {"readout.linear": 0.0})
    lin = lambda t: jax.tree.leaves(t["readout"]["linear"])  # noqa: E731
    assert all(bool((a == b).all()) for a, b in zip(lin(trainable), lin(moved)))
    assert any(bool((a != b).any()) for a, b in zip(jax.tree.leaves(trainable), jax.tree.leaves(moved)))


def test_step_probe_follows_the_updates_it_names():
    """One SGD update is ``θ - lr · clip(g)`` of a hand-written gradient at the named noise key, scored by
    a Python loop over the fixed draw; Adam's first update moves no coordinate by more than its rate; the
    frozen linear path never moves."""
    import optax

    from esl_mjx.learn.training import scale_by_module
    from esl_mjx.multitask.recipe_selection import InnerFold
    from studies.bptt_recipe.step_probe import parse_spec, probe_steps

    cfg = tiny(shapes=("C",), optimiser=OptimiserConfig(module_lr=(("readout.linear", 0.0),)))
    lr, draws = 1e-3, 1
    out = probe_steps(cfg, 1.0, [("sgd", lr), ("adam", lr)], at=(1,), draws=draws)
    data, run = _data(cfg), cfg.run
    inner = InnerFold(cfg, data, 1.0, data.train_ids.shape[1] - 1)
    warm, sub = inner.warm(), inner.sub

    def objective(t, key):  # jitted below: one compile serves every evaluation
        return mtt.loss_fn(t, inner.fixed, inner.graphdef, "esl", sub.inputs, sub.targets, sub.images, key,
                           run.data.input_noise, run.data.noise_from_window, mtt.cuts_w_gradient(run))

    loss = jax.jit(objective)

    def fixed_loss(t):
        return np.mean([float(loss(t, k)) for k in jax.random.split(jax.random.key(0), draws)])

    assert out["warm_start"]["loss"] == pytest.approx(fixed_loss(warm), rel=1e-5)
    g = jax.jit(jax.grad(objective))(warm, jax.random.fold_in(jax.random.key(1), 0))
    g = scale_by_module({"readout.linear": 0.0}).update(g, optax.EmptyState())[0]
    scale = min(1.0, run.optimiser.clip_norm / float(optax.global_norm(g)))
    by_hand = jax.tree.map(lambda p, d: p - lr * scale * d, warm, g)
    assert out["runs"][f"sgd:{lr!r}"]["loss"][0] == pytest.approx(fixed_loss(by_hand), rel=1e-5)
    assert out["runs"][f"sgd:{lr!r}"]["loss"][0] != out["warm_start"]["loss"]
    adam = out["runs"][f"adam:{lr!r}"]
    assert 0.5 * lr < adam["mean_abs_move"] and adam["max_abs_move"] <= lr * (1 + 1e-5)
    assert all(r["frozen_max_move"] == 0.0 for r in out["runs"].values())
    with pytest.raises(InvalidConfigError, match="lion:1"):
        parse_spec("lion:1")
