"""Choosing the BPTT recipe (peak rate, steps) of a multi-task model without the scored demos.

One inner validation demo: the last training demo of every shape is set aside
(:func:`esl_mjx.multitask.ridge_selection.inner_data`: windows sliced, images drawn from the rest),
the model is warm-started on the other demos as the run will be (at the λ already chosen), and each
peak rate of ``cfg.bptt_lrs`` trains it for ``run.optimiser.steps`` steps with the run's whole schedule scaled
to that peak (:func:`scaled_run`). Every ``cfg.val_every`` steps it draws the validation demo of
every shape from its start, closed loop. With ``cfg.val_demos`` = m > 1 the last m training demos
are validation demos in turn (m inner folds, each its own warm start and fine-tunes) and a
(rate, step) is scored by the mean of their curves: one demo's score moves by about as much as a
fine-tune does (docs/results/multitask.md). The recipe is the (rate, step count) of the lowest
mean Fréchet there, step 0 (the warm start itself) included and fewer steps first among equals: a
fine-tune that does not help the validation demos is not run. The caller then trains on every
training demo with that recipe (the candidate's schedule, stopped at its step count). With a ``memo``
(:class:`~esl_mjx.run.stage_memo.StageMemo`) each rate's curve is kept as its fine-tune ends, so an
interrupted run trains only the rates it had not finished.

>>> mean_curves([{"0.1": {"val_frechet": [3.0, 2.0], "loss": [1.0]}},
...              {"0.1": {"val_frechet": [1.0, 3.0], "loss": [3.0]}}])
{'0.1': {'val_frechet': [2.0, 2.5], 'loss': [2.0]}}
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.protocol import split
from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import evaluate_drawings, make_params
from esl_mjx.multitask.model import init_multitask, make_multitask_policy
from esl_mjx.multitask.ridge_selection import inner_data
from esl_mjx.run.stage_memo import StageMemo

__all__ = ["scaled_run", "mean_curves", "InnerFold", "select_recipe"]


def scaled_run(run: RunConfig, lr_peak: float) -> RunConfig:
    """``run`` with its whole schedule (init, peak, end rates) scaled so that the peak is ``lr_peak``."""
    f = lr_peak / run.optimiser.lr_peak
    opt = run.optimiser
    return dataclasses.replace(run, optimiser=dataclasses.replace(opt, lr_init=opt.lr_init * f, lr_peak=lr_peak,
                                                                  lr_end=opt.lr_end * f))


def _fixed(run: RunConfig) -> dict:
    opt = run.optimiser
    return {"selection": "fixed", "lr_init": opt.lr_init, "lr_peak": opt.lr_peak, "lr_end": opt.lr_end, "steps": opt.steps}


def mean_curves(per_demo: list[dict]) -> dict:
    """The curves of every rate averaged over the validation demos, step by step."""
    return {lr: {k: [sum(x) / len(x) for x in zip(*(c[lr][k] for c in per_demo))] for k in ("val_frechet", "loss")}
            for lr in per_demo[0]}


def select_recipe(cfg: MultiTaskConfig, data: mtt.MultiTaskData, lam: float,
                  log: Callable[[str], None] = print, memo: StageMemo | None = None) -> tuple[RunConfig, dict]:
    """``(run of the chosen recipe, record)``; without ``cfg.bptt_lrs`` (or steps) the run as it is.

    The record: ``selection``, the chosen ``lr_init`` / ``lr_peak`` / ``lr_end`` / ``steps``, and for
    ``"inner_val"`` the validation demos' positions (``val_demos``; ``val_demo`` the first), ``val_every``
    and per rate ``val_frechet`` (one per ``val_every`` steps from step 0) and ``loss`` (the training
    loss at those steps), their mean over the validation demos in ``curves`` and each demo's in
    ``curves_per_demo``. ``memo``: each demo's warm-start validation score (``warm_start``) and finished
    rate curves (``lr<rate>_steps<steps>``), keys prefixed ``val<v>/`` for all but the last demo.
    """
    run = cfg.run
    if not cfg.bptt_lrs or run.optimiser.steps == 0:
        return run, _fixed(run)
    n, memo = data.train_ids.shape[1], memo or StageMemo()
    if cfg.val_demos >= n:
        raise InvalidConfigError(f"val_demos={cfg.val_demos}: needs more training demos than its {n}")
    vs = list(range(n - 1, n - 1 - cfg.val_demos, -1))
    per_demo = [_rate_curves(cfg, data, lam, v, log, memo.scope("" if v == n - 1 else f"val{v}/")) for v in vs]
    curves = mean_curves([c for c, _ in per_demo])
    _, k, lr = min((v_, k_, lr_) for lr_ in cfg.bptt_lrs for k_, v_ in enumerate(curves[str(lr_)]["val_frechet"]))
    scaled = scaled_run(run, lr)
    chosen = dataclasses.replace(scaled, optimiser=dataclasses.replace(scaled.optimiser, steps=k * cfg.val_every))
    return chosen, {**_fixed(chosen), "selection": "inner_val", "val_demo": vs[0], "val_demos": vs,
                    "val_every": cfg.val_every, "lrs": list(cfg.bptt_lrs), "curves": curves,
                    "curves_per_demo": {str(v): c for v, (c, _) in zip(vs, per_demo)},
                    "warm_start_val_frechet": sum(s for _, s in per_demo) / len(vs)}


class InnerFold:
    """Validation demo ``v`` of every shape set aside from the training demos: the inner data ``sub``,
    the model's parts, its warm start on ``sub`` at λ ``lam`` (fitted on first use, once) and the
    validation score of a trainable state (mean closed-loop Fréchet over the shapes)."""

    def __init__(self, cfg: MultiTaskConfig, data: mtt.MultiTaskData, lam: float, v: int):
        self.cfg, self.lam, self.norm, self.v = cfg, lam, data.norm, v
        self.sub, self.val = inner_data(cfg, data, v), mtt.training_demos(data)[:, v:v + 1]
        self.graphdef, self._init, self.fixed = init_multitask(cfg)
        self.policy = make_multitask_policy(cfg, self.graphdef)
        self._warm = None

    @classmethod
    def last_of_run(cls, cfg: MultiTaskConfig, lam: float) -> InnerFold:
        """The inner fold of ``cfg``'s own training demos (its protocol and fold) whose last demo is
        the validation demo: the one the recipe's last validation curve is scored on."""
        data = mtt.prepare_data(cfg, train_idx=split(cfg.run.protocol, cfg.run.fold)[0])
        return cls(cfg, data, lam, data.train_ids.shape[1] - 1)

    def warm(self):
        """The trainable state after the run's warm start (the initial one without ``run.readout.warm_start``)."""
        if self._warm is None:
            run = self.cfg.run
            model = nnx.merge(self.graphdef, self._init, self.fixed)
            if run.readout.warm_start:
                mtt.warm_start_esl(model, self.sub, self.lam, run.data.input_noise, run.data.noise_from_window,
                                   seed=run.seed)
            self._warm = nnx.split(model, nnx.Param, ...)[1]
        return self._warm

    def score(self, trainable) -> float:
        params = make_params(self.cfg.run.model, self.graphdef, trainable, self.fixed, self.norm, self.sub.images)
        return float(evaluate_drawings(self.policy, params, self.val, self.cfg.shapes)["frechet"].mean())


def _rate_curves(cfg: MultiTaskConfig, data: mtt.MultiTaskData, lam: float, v: int,
                 log: Callable[[str], None], memo: StageMemo) -> tuple[dict, float]:
    """Validation demo ``v`` of every shape: each rate's curve (fine-tuned on the other training demos)
    and the warm start's score."""
    run, inner = cfg.run, InnerFold(cfg, data, lam, v)
    sub, graphdef, fixed, score = inner.sub, inner.graphdef, inner.fixed, inner.score

    def fine_tune(lr: float, s0: float) -> dict:  # the schedule scaled to peak lr; validation every val_every
        scale = jnp.float32(lr / run.optimiser.lr_peak)
        state, curve, losses = init_train_state(run, inner.warm()), [s0], []
        for i in range(run.optimiser.steps):
            state, m = step(state, fixed, sub.inputs, sub.targets, sub.images, scale)
            if cfg.refit_every and (i + 1) % cfg.refit_every == 0:  # as the run will (pipeline.train_model)
                state = mtt.refit_state(state, graphdef, fixed, cfg, sub, lam)
            if (i + 1) % cfg.val_every == 0:
                curve.append(score(state.trainable))
                losses.append(float(m["loss"]))
        return {"val_frechet": curve, "loss": losses}

    s0, curves = memo("warm_start", lambda: score(inner.warm())), {}
    step = jax.jit(mtt.make_train_step(graphdef, cfg, with_metrics=True))
    for lr in cfg.bptt_lrs:
        key = f"lr{lr!r}_steps{run.optimiser.steps}"  # a rerun may train longer (run_dir.MAY_DIFFER): its own curve
        t, kept = time.time(), key in memo
        curves[str(lr)] = memo(key, lambda: fine_tune(lr, s0))
        log(f"recipe selection: validation demo {v}, peak {lr:g}, {run.optimiser.steps} steps "
            f"({'kept' if kept else f'{time.time() - t:.0f} s'}): validation Fréchet "
            + " ".join(f"{x:.2f}" for x in curves[str(lr)]["val_frechet"]))
    return curves, s0
