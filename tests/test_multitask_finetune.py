"""The multi-task BPTT fine-tune from the ridge warm start: the frozen linear path stays bit-identical
while the conditioner and the MLP branch train, and a run's metrics.json records its choices (λ by inner
folds, the recipe by the validation demo, each the argmin of its recorded scores) and the warm start's
score on the scored demos beside the final one."""

import dataclasses
import json

import jax
import numpy as np
import pytest
from flax import nnx

from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                  RunConfig)
from esl_mjx.learn.protocol import split
from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import pipeline
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.pipeline import train_and_evaluate

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
TINY_RUN = RunConfig(model="esl", hidden=8, protocol="heldout", fold=2,
                     reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                     data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1),
                     readout=ReadoutConfig(kind="linear+mlp", warm_start=True),
                     optimiser=OptimiserConfig(module_lr=(("readout.linear", 0.0),)),
                     evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,
                                                push_radii=(5.0,), push_angles=2))
TWO_STEPS = dataclasses.replace(TINY_RUN.optimiser, steps=2, warmup_steps=1, decay_steps=1)
GRID = (1e-4, 1e-1)


def tiny(bptt_lrs=(), **run) -> MultiTaskConfig:
    """``run``: RunConfig fields (or parts) over :data:`TINY_RUN`."""
    return MultiTaskConfig(shapes=("C",), run=dataclasses.replace(TINY_RUN, **run), demos_per_step=6,
                           zero_conditioner=False, bptt_lrs=bptt_lrs, val_every=1, **TINY)


def _quiet(*_):
    pass


def _data(cfg):
    return mtt.prepare_data(cfg, train_idx=split(cfg.run.protocol, cfg.run.fold)[0])


def test_frozen_linear_path_stays_bit_identical_through_bptt_steps():
    cfg = tiny(optimiser=dataclasses.replace(TWO_STEPS, lr_peak=1e-2))
    data = _data(cfg)
    g, tr, fx = mt.init_multitask(cfg)
    model = mtt.warm_start_esl(nnx.merge(g, tr, fx), data, 1e-2)
    start = nnx.split(model, nnx.Param, ...)[1]
    step = jax.jit(mtt.make_train_step(g, cfg, with_metrics=True))
    state = init_train_state(cfg.run, start)
    for _ in range(2):
        state, m = step(state, fx, data.inputs, data.targets, data.images)
    before, after = nnx.to_pure_dict(start), nnx.to_pure_dict(state.trainable)
    for leaf in ("kernel", "bias"):
        a, b = np.asarray(before["readout"]["linear"][leaf]), np.asarray(after["readout"]["linear"][leaf])
        assert a.tobytes() == b.tobytes() and np.abs(a).max() > 0  # fitted, and untouched
    moved = [float(np.abs(np.asarray(x) - np.asarray(y)).max()) for x, y in
             zip(jax.tree.leaves(before["embed"]), jax.tree.leaves(after["embed"]))]
    assert min(moved) > 0  # every conditioner leaf trains ...
    assert float(np.abs(np.asarray(after["readout"]["mlp"]["layers"][1]["kernel"])).max()) > 0  # ... and the MLP branch
    assert float(m["grad_norm"]) > 0


def test_metrics_record_the_choices_and_the_warm_start_on_the_scored_demos(tmp_path, monkeypatch):
    cfg = tiny(readout=dataclasses.replace(TINY_RUN.readout, warm_ridges=GRID, ridge_selection="inner_folds"),
               optimiser=TWO_STEPS, bptt_lrs=(3e-2,),
               evaluation=dataclasses.replace(TINY_RUN.evaluation, start_radii=()))
    m = train_and_evaluate(cfg, tmp_path, log=_quiet)
    stored = json.loads((tmp_path / "metrics.json").read_text())
    assert stored["ridge_selection"]["grid"] == list(GRID) and set(stored["ridge_selection"]["by_ridge"]) == {
        str(v) for v in GRID}
    assert stored["ridge"] == stored["ridge_selection"]["ridge"] == json.loads((tmp_path / "warm_start.json"
                                                                                ).read_text())["ridge"]
    by = stored["ridge_selection"]["by_ridge"]
    assert stored["ridge"] == min(GRID, key=lambda lam: by[str(lam)]["score"])
    b = stored["bptt"]  # the recipe: the lowest validation score over (rate, step), step 0 (the warm start) included
    assert (b["selection"], b["val_demo"], b["lrs"], set(b["curves"])) == ("inner_val", 5, [3e-2], {"0.03"})
    curves = {float(lr): c["val_frechet"] for lr, c in b["curves"].items()}
    assert all(len(c) == 3 and c[0] == b["warm_start_val_frechet"] for c in curves.values())  # steps 0, 1, 2
    best = min((v, k, lr) for lr, c in curves.items() for k, v in enumerate(c))
    assert stored["bptt_steps"] == b["steps"] == m["steps"] == best[1]
    assert stored["lr_peak"] == b["lr_peak"] and (best[1] == 0 or b["lr_peak"] == best[2])
    # the warm start's score on the scored (held-out) demo, beside the final model's
    assert stored["warm_start_scored_frechet"] == stored["warm_start_heldout_frechet"] > 0
    assert stored["frechet_mean"] > 0 and (b["steps"] > 0 or stored["frechet_mean"] == pytest.approx(
        stored["warm_start_scored_frechet"], rel=1e-6))

    def chosen_again(*_):
        raise AssertionError("a rerun chose again")

    monkeypatch.setattr(pipeline, "select_ridge", chosen_again)  # a rerun reads its choices back
    monkeypatch.setattr(pipeline, "select_recipe", chosen_again)
    again, rec = pipeline.choose(cfg, None, tmp_path / pipeline.CHOICES)
    assert rec["bptt"] == b and (again.run.readout.ridge, again.run.optimiser.steps, again.run.optimiser.lr_peak) == (
        stored["ridge"], b["steps"], b["lr_peak"]) and again.bptt_lrs == ()


@pytest.mark.slow
def test_a_traced_lr_scale_is_the_scaled_schedule():
    from esl_mjx.multitask.recipe_selection import scaled_run

    cfg = tiny(optimiser=TWO_STEPS)
    data = _data(cfg)
    g, tr, fx = mt.init_multitask(cfg)
    scaled = scaled_run(cfg.run, 3 * cfg.run.optimiser.lr_peak)
    a, ma = jax.jit(mtt.make_train_step(g, cfg, with_metrics=True))(init_train_state(cfg.run, tr), fx, data.inputs,
                                                                     data.targets, data.images, np.float32(3.0))
    sc = dataclasses.replace(cfg, run=scaled)
    b, mb = jax.jit(mtt.make_train_step(g, sc, with_metrics=True))(init_train_state(scaled, tr), fx, data.inputs,
                                                                    data.targets, data.images)
    assert float(ma["lr"]) == pytest.approx(float(mb["lr"]), rel=1e-3)  # float32 schedule arithmetic
    for x, y in zip(jax.tree.leaves(a.trainable), jax.tree.leaves(b.trainable)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-8)
