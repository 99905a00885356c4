"""Refitting the multi-task ESL's frozen linear path after BPTT moved its conditioner (``refit_every``).

References: the optimality condition of the ridge problem, checked in float64 NumPy on the states and
the MLP branch (a tanh MLP written out here), independent of the Cholesky solve the code uses; the
warm start (MLP branch 0) as the special case; a run's last refit against one more refit of its
final model (nothing left to move), and the same run without refits keeping the warm start's path.
"""

import dataclasses

import numpy as np
import pytest
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import DataConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.protocol import split
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import pipeline
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.run.checkpoint_store import CheckpointStore

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
RUN = RunConfig(model="esl", hidden=8, protocol="heldout", fold=2, checkpoint_every=2,
                readout=ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=0.5),
                reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1),
                optimiser=OptimiserConfig(steps=4, lr_peak=1e-3, module_lr=(("readout.linear", 0.0),)))


def tiny(refit_every: int = 0, **run) -> MultiTaskConfig:
    return MultiTaskConfig(shapes=("C", "L"), run=dataclasses.replace(RUN, **run), demos_per_step=6,
                           zero_conditioner=False, refit_every=refit_every, **TINY)


def _data(cfg):
    return mtt.prepare_data(cfg, train_idx=split(cfg.run.protocol, cfg.run.fold)[0])


def _linear(model):
    return np.asarray(model.readout.linear.kernel[...], np.float64), np.asarray(model.readout.linear.bias[...],
                                                                              np.float64)


def _mlp(model, x):  # the MLP branch written out: tanh between layers, none after the last
    for i, layer in enumerate(model.readout.mlp.layers):
        x = x @ np.asarray(layer.kernel[...], np.float64) + np.asarray(layer.bias[...], np.float64)
        x = np.tanh(x) if i < len(model.readout.mlp.layers) - 1 else x
    return x


def test_refit_solves_the_ridge_problem_on_the_residual_of_the_mlp_branch():
    cfg = tiny()
    data = _data(cfg)
    model = nnx.merge(*mt.init_multitask(cfg))
    last = model.readout.mlp.layers[-1]
    last.kernel[...] = 0.3 * np.random.default_rng(0).normal(size=last.kernel[...].shape).astype(np.float32)
    mtt.refit_linear(model, data, 0.5, cfg.run.data.input_noise, cfg.run.data.noise_from_window, seed=0)
    xs, ys = mtt.readout_states(model, "esl", data, cfg.run.data.input_noise, cfg.run.data.noise_from_window, seed=0)
    x, y = np.asarray(xs, np.float64), np.asarray(ys, np.float64)
    r = y - _mlp(model, x)
    assert np.abs(r - y).max() > 0.1  # the branch is not 0: the residual matters
    w, b = _linear(model)
    err = x @ w + b - r
    grad_w, grad_b = x.T @ err + 0.5 * w, err.sum(0) + 0.5 * b  # ∇ of ½‖XW + b − R‖² + ½λ(‖W‖² + ‖b‖²): 0 there
    scale = np.abs(x.T @ r).max()
    assert np.abs(grad_w).max() < 1e-4 * scale and np.abs(grad_b).max() < 1e-4 * np.abs(r).sum(0).max()
    # with the branch at 0 it is the warm start
    fresh = nnx.merge(*mt.init_multitask(cfg))
    mtt.warm_start_esl(fresh, data, 0.5, cfg.run.data.input_noise, cfg.run.data.noise_from_window, seed=0)
    again = nnx.merge(*mt.init_multitask(cfg))
    mtt.refit_linear(again, data, 0.5, cfg.run.data.input_noise, cfg.run.data.noise_from_window, seed=0)
    np.testing.assert_allclose(_linear(again)[0], _linear(fresh)[0], rtol=1e-6, atol=1e-7)


def test_a_run_ends_refitted_and_without_refits_keeps_the_warm_start_path(tmp_path):
    for every, name in ((2, "refit"), (0, "frozen")):
        cfg = tiny(every)
        data = _data(cfg)
        store = CheckpointStore(tmp_path / name)
        try:
            g, tr, fx = pipeline.train_model(cfg, data, store, log=lambda *_: None)
        finally:
            store.close()
        model = nnx.merge(g, tr, fx)
        w, b = _linear(model)
        ref = nnx.merge(g, tr, fx, copy=True)
        if every:  # the last step (4) refitted: one more refit moves nothing
            mtt.refit_linear(ref, data, cfg.run.readout.ridge, cfg.run.data.input_noise, cfg.run.data.noise_from_window,
                             seed=0)
        else:  # the path is the warm start's
            ref = nnx.merge(*mt.init_multitask(cfg))
            mtt.warm_start_esl(ref, data, cfg.run.readout.ridge, cfg.run.data.input_noise,
                               cfg.run.data.noise_from_window, seed=0)
        np.testing.assert_allclose(w, _linear(ref)[0], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(b, _linear(ref)[1], rtol=1e-4, atol=1e-5)
        if every:
            refitted = w
        else:
            assert np.abs(refitted - w).max() > 1e-4  # BPTT moved the conditioner: the refit moved the path


def test_refit_every_is_refused_when_bad():
    for bad, match in ((-1, "refit_every=-1"), (True, "refit_every=True"), (1.5, "refit_every=1.5")):
        with pytest.raises(InvalidConfigError, match=match):
            tiny(bad)
    with pytest.raises(InvalidConfigError, match="warm-started ESL"):
        tiny(2, readout=dataclasses.replace(RUN.readout, warm_start=False))
    with pytest.raises(InvalidConfigError, match="warm-started ESL"):
        dataclasses.replace(tiny(), refit_every=2, run=RunConfig(model="ff"))
