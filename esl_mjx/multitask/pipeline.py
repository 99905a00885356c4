"""One multi-task run from config to outputs: ``train_and_evaluate(config, workdir)`` (paper, Table 2).

Trains one model on every shape of ``cfg.shapes`` (ESL, FF, FF + ensembling: gradient steps,
checkpointed every ``run.checkpoint_every`` steps and resumed on rerun; the ESL may start from
the ridge warm start of its linear path; ESN: the closed-form ridge readout), draws every demo
of every shape closed-loop, and writes the run layout of :mod:`esl_mjx.multitask.run_dir`:
``metrics.json``, ``rollouts.npz`` (``pred_<shape>`` (7, 1009, 2), ``demo_<shape>`` (7, 1000, 2),
``heldout_pred_<shape>`` (1009, 2)), checkpoints and ``tb/`` (the training loss).
"""

from __future__ import annotations

import os
import pathlib
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx
from tensorboardX import SummaryWriter

from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import drawing_latency_ms, evaluate_drawings, make_params
from esl_mjx.multitask.run_dir import HELDOUT_CHECKPOINTS, adopt_old_checkpoint, prepare_run_dir
from esl_mjx.run.atomic_write import write_json, write_npz
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_files import CHECKPOINTS, METRICS, ROLLOUTS, TB

__all__ = ["train_model", "train_and_evaluate"]

Log = Callable[[str], None]


def _warm_start(cfg: MultiTaskConfig, data: mtt.MultiTaskData, graphdef, trainable, fixed, log: Log):
    """Ridge fit of the ESL's linear path g_θ (f_θ = 0 at init or random, ``zero_conditioner``)."""
    t = time.time()
    run = cfg.run
    model = mtt.warm_start_esl(nnx.merge(graphdef, trainable, fixed), data, run.ridge, run.input_noise,
                               run.noise_from_window, seed=run.seed)
    log(f"warm start: ridge fit in {time.time() - t:.0f} s")
    return init_train_state(run, nnx.split(model, nnx.Param, ...)[1])


def train_model(cfg: MultiTaskConfig, data: mtt.MultiTaskData, store: CheckpointStore, log: Log = print,
                tb=None, tag: str = "train"):
    """(graphdef, trainable, fixed) after training (or the ESN ridge fit), resuming from ``store``.

    ``tb``: a TensorBoard writer; the loss goes to ``<tag>/loss``, written at each checkpoint so
    that a resumed run logs every step once.
    """
    run = cfg.run
    graphdef, trainable, fixed = mt.init_multitask(cfg)
    if run.model == "esn":
        model = mtt.fit_esn(nnx.merge(graphdef, trainable, fixed), data, run.ridge, run.input_noise,
                            run.noise_from_window, seed=run.seed)
        return (*nnx.split(model, nnx.Param, ...),)
    state = init_train_state(run, trainable)
    adopt_old_checkpoint(store.directory.parent, store, state)
    start, saved = store.restore_newest_valid(state)  # a damaged newest one is set aside: the older one
    if start is not None:
        state = saved
        log(f"resumed from step {start}")
    elif run.warm_start:
        state = _warm_start(cfg, data, graphdef, trainable, fixed, log)
        store.save(0, state)
    step_fn = jax.jit(mtt.make_train_step(graphdef, cfg))
    losses, t0 = [], time.time()
    for i in range(int(state.step), run.steps):
        state, loss = step_fn(state, fixed, data.inputs, data.targets, data.images)
        losses.append((i + 1, loss))  # device scalars: read back at checkpoints and log lines only
        if (i + 1) % run.checkpoint_every == 0 or i + 1 == run.steps:
            store.save(i + 1, state)
            if tb is not None:
                for step, value in losses:
                    tb.add_scalar(f"{tag}/loss", float(value), step)
            losses = []
        if i % 100 == 0 or i + 1 == run.steps:
            log(f"step {i + 1}/{run.steps} loss {float(loss):.5f} ({time.time() - t0:.0f} s)")
    return graphdef, state.trainable, fixed


def _per_shape(shapes, values) -> dict[str, float]:
    return {s: float(np.mean(v)) for s, v in zip(shapes, values)}


def _train(cfg: MultiTaskConfig, data, wd: pathlib.Path, subdir: str, log: Log, tb, tag: str):
    store = CheckpointStore(wd, subdir=subdir)
    try:
        return train_model(cfg, data, store, log, tb, tag)
    finally:
        store.close()


def train_and_evaluate(cfg: MultiTaskConfig, workdir: str | os.PathLike, log: Log = print) -> dict:
    """Trains (resumably), draws every demo of every shape closed-loop, writes metrics and rollouts;
    returns the metrics. Another run's ``workdir`` is refused before any compute."""
    wd = prepare_run_dir(workdir, cfg)
    tb = SummaryWriter(str(wd / TB))
    try:
        metrics, arrays = _train_and_draw(cfg, wd, log, tb)
    finally:
        tb.close()
    write_npz(wd / ROLLOUTS, **arrays)
    write_json(wd / METRICS, metrics)
    log(f"{metrics['model']} on {len(cfg.shapes)} shapes: Fréchet {metrics['frechet_mean']:.3f}, held-out "
        f"{metrics['heldout_frechet_mean']}, latency {metrics['latency_ms']:.2f} ms")
    return metrics


def _train_and_draw(cfg: MultiTaskConfig, wd: pathlib.Path, log: Log, tb) -> tuple[dict, dict]:
    """(metrics, rollout arrays) of the model and, with ``cfg.heldout``, the leave-one-demo-out model."""
    run, t0 = cfg.run, time.time()
    data = mtt.prepare_data(cfg)
    graphdef, trainable, fixed = _train(cfg, data, wd, CHECKPOINTS, log, tb, "train")
    train_s = time.time() - t0
    policy = mt.make_multitask_policy(cfg, graphdef)
    params = make_params(run.model, graphdef, trainable, fixed, data.norm, data.images)
    ev = evaluate_drawings(policy, params, data.demos, cfg.shapes, run.noise_scales, run.noise_repeats, run.seed)
    lat = drawing_latency_ms(policy, run.model, graphdef, trainable, fixed, data.norm, data.images[:1],
                             jnp.asarray(data.demos[0, 0, 0]), run.latency_repeats)
    arrays = {f"pred_{s}": ev["pred"][i] for i, s in enumerate(cfg.shapes)}
    arrays.update({f"demo_{s}": data.demos[i] for i, s in enumerate(cfg.shapes)})
    held = None
    if cfg.heldout:  # leave-one-demo-out: train on demos 0-5, draw demo 6 from its start
        hdata = mtt.prepare_data(cfg, heldout=True)
        hg, ht, hf = _train(cfg, hdata, wd, HELDOUT_CHECKPOINTS, log, tb, "heldout")
        hparams = make_params(run.model, hg, ht, hf, hdata.norm, hdata.images)
        held = evaluate_drawings(mt.make_multitask_policy(cfg, hg), hparams, data.demos[:, 6:7], cfg.shapes)
        arrays.update({f"heldout_pred_{s}": held["pred"][i, 0] for i, s in enumerate(cfg.shapes)})
    metrics = {
        "model": run.model, "shapes": list(cfg.shapes), "seed": run.seed, "steps": run.steps,
        "frechet_mean": float(ev["frechet"].mean()), "frechet_per_demo": ev["frechet"].tolist(),
        "per_shape": _per_shape(cfg.shapes, ev["frechet"]),
        "jerk_mean": float(ev["jerk"].mean()), "dtw_velocity_mean": float(ev["dtw_velocity"].mean()),
        "latency_ms": lat["median_ms"], "latency": lat, "device": jax.devices()[0].device_kind,
        "noise_sweep": ev["noise_sweep"],
        "heldout_frechet_mean": None if held is None else float(held["frechet"].mean()),
        "heldout_per_shape": None if held is None else _per_shape(cfg.shapes, held["frechet"]),
        "train_seconds": train_s, "total_seconds": time.time() - t0,
    }
    for name in ("frechet_mean", "heldout_frechet_mean", "latency_ms"):
        if metrics[name] is not None:
            tb.add_scalar(f"eval/{name}", metrics[name], run.steps)
    return metrics, arrays
