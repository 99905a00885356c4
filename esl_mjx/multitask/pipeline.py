"""One multi-task run from config to outputs: ``train_and_evaluate(config, workdir)`` (paper, Table 2).

Trains one model on every shape of ``cfg.shapes`` (ESL, FF, FF + ensembling: gradient steps,
checkpointed every ``run.checkpoint_every`` steps and resumed on rerun; the ESL may start from
the ridge warm start of its linear path; ESN: the closed-form ridge readout) on the demos that
``cfg.run.protocol`` / ``cfg.run.fold`` pick (:func:`esl_mjx.learn.protocol.split`), draws the
scored demos of every shape closed-loop, and writes the run layout of
:mod:`esl_mjx.multitask.run_dir`: ``metrics.json``, ``rollouts.npz`` (``pred_<shape>`` (D, 1009, 2),
``demo_<shape>`` (D, 1000, 2) of the D scored demos), checkpoints and ``tb/`` (the training loss).

Protocols: ``"train"`` trains on and scores all 7 demos of every shape (with ``cfg.heldout``
also the legacy second model on demos 0-5 that draws demo 6: ``heldout_pred_<shape>``
(1009, 2)); ``"heldout"`` fold k trains on the other 6 demos of every shape (normaliser,
character images and the ESL's warm start from those alone) and scores demo k of every shape
from its own start; no fold runs all 7 folds in ``folds/<k>/`` (each its own resumable run)
and reports their mean. Every run also scores the start-perturbation, convergence and push probes
(:mod:`esl_mjx.learn.push`; over the folds of a held-out run, the mean of each fold's medians).

Before training, a run makes its choices on its training demos alone (:func:`choose`, kept in
``choices.json``): the ridge λ of the ESN and of the ESL's warm start by inner leave-one-demo-out
(:mod:`esl_mjx.multitask.ridge_selection`), and the BPTT peak rate and step count on an inner
validation demo (:mod:`esl_mjx.multitask.recipe_selection`). Until they are all made, each finished
stage (an inner fold of a λ grid, a rate's fine-tune) is kept in ``choices_progress.json``
(:class:`~esl_mjx.run.stage_memo.StageMemo`), so an interrupted run resumes its choice where it
stopped, as it resumes training from its last checkpoint. ``metrics.json`` records them
(``ridge``, ``ridge_selection``, ``bptt``, ``bptt_steps``, ``lr_peak``) and, for a warm-started ESL,
the warm start's score on the scored demos beside the final one (``warm_start_scored_frechet``).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.protocol import N_DEMOS, split
from esl_mjx.learn.push import push_metrics
from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import (convergence, drawing_latency_ms, evaluate_drawings, make_params,
                                          start_perturbation)
from esl_mjx.multitask.recipe_selection import select_recipe
from esl_mjx.multitask.reservoir_selection import RESERVOIR_KEYS, select_reservoir, with_reservoir
from esl_mjx.multitask.ridge_selection import select_ridge
from esl_mjx.multitask.run_dir import HELDOUT_CHECKPOINTS, adopt_old_checkpoint, prepare_run_dir
from esl_mjx.run.atomic_write import write_json, write_npz
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import CHECKPOINTS, METRICS, ROLLOUTS, read_json
from esl_mjx.run.stage_memo import StageMemo
from esl_mjx.run.tensorboard import ScalarLog

__all__ = ["choose", "chosen_config", "read_chosen_esl", "train_model", "train_and_evaluate", "fold_mean"]

Log = Callable[[str], None]
WARM_START = "warm_start.json"  # the ESL's warm start scored (written once, when it is fitted)
WARM_START_HELDOUT = "warm_start_heldout.json"  # ... of the legacy held-out model
CHOICES = "choices.json"  # λ and the BPTT recipe, chosen on the training demos (:func:`choose`)
CHOICES_HELDOUT = "choices_heldout.json"  # ... of the legacy held-out model


def _warm_start(cfg: MultiTaskConfig, data: mtt.MultiTaskData, graphdef, trainable, fixed, log: Log):
    """Ridge fit of the ESL's linear path g_θ (f_θ = 0 at init or random, ``zero_conditioner``) at
    ``run.readout.ridge``."""
    t = time.time()
    run = cfg.run
    model = mtt.warm_start_esl(nnx.merge(graphdef, trainable, fixed), data, run.readout.ridge, run.data.input_noise,
                               run.data.noise_from_window, seed=run.seed)
    log(f"warm start: ridge fit (λ {run.readout.ridge:g}) in {time.time() - t:.0f} s")
    return init_train_state(run, nnx.split(model, nnx.Param, ...)[1])


def choose(cfg: MultiTaskConfig, data: mtt.MultiTaskData, path: pathlib.Path, log: Log = print
           ) -> tuple[MultiTaskConfig, dict]:
    """The run's choices made on its training demos alone, once (kept in ``path``, read back on a rerun):
    the ridge λ (:func:`~esl_mjx.multitask.ridge_selection.select_ridge`; the ESN, an ESL warm start), with
    ``cfg.reservoir_grid`` the reservoir values too (:func:`~esl_mjx.multitask.reservoir_selection.select_reservoir`),
    and the BPTT recipe (:func:`~esl_mjx.multitask.recipe_selection.select_recipe`). Returns the config
    that trains with them (one reservoir, one λ, the chosen rates and steps) and the record. The stages
    finished before an interruption are read from ``<path stem>_progress.json`` (removed once ``path``
    is written)."""
    if path.is_file():
        rec = read_json(path)
    else:
        rec, memo = {}, StageMemo(path.with_name(f"{path.stem}_progress.json"))
        ridge_fit = cfg.run.model == "esn" or cfg.run.readout.warm_start
        if ridge_fit and cfg.reservoir_grid:
            rec["reservoir"], rec["ridge"], rec["ridge_selection"], rec["reservoir_selection"] = select_reservoir(
                cfg, data, log, memo.scope("ridge/"))
        elif ridge_fit:
            rec["ridge"], rec["ridge_selection"] = select_ridge(cfg, *mt.init_multitask(cfg), data, log,
                                                                memo.scope("ridge/"))
        else:
            rec["ridge"] = cfg.run.readout.ridge
        at_ridge = chosen_config(cfg, rec)
        rec["bptt"] = select_recipe(at_ridge, data, rec["ridge"], log, memo.scope("recipe/"))[1]
        write_json(path, rec)
        memo.clear()
    b = rec["bptt"]
    cfg = chosen_config(cfg, rec)
    run = dataclasses.replace(cfg.run, optimiser=dataclasses.replace(cfg.run.optimiser, lr_init=b["lr_init"],
                                                                     lr_peak=b["lr_peak"], lr_end=b["lr_end"],
                                                                     steps=b["steps"]))
    return dataclasses.replace(cfg, run=run, bptt_lrs=()), rec


def chosen_config(cfg: MultiTaskConfig, rec: dict) -> MultiTaskConfig:
    """``cfg`` at the chosen λ (and reservoir values, where they were chosen), with nothing left to choose."""
    cfg = with_reservoir(cfg, rec.get("reservoir", {}))
    readout = dataclasses.replace(cfg.run.readout, ridge=rec["ridge"], warm_ridges=())
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, readout=readout))


def read_chosen_esl(run_dir: str | os.PathLike) -> tuple[MultiTaskConfig, dict]:
    """(:func:`chosen_config`, the choices record) of an ESL run folder: its ``config.json`` and
    :data:`CHOICES` (written once its reservoir, λ and recipe are chosen). A missing file or another
    model raises :class:`~esl_mjx.errors.InvalidConfigError` naming the folder."""
    run = pathlib.Path(run_dir)
    if not (run / "config.json").is_file() or not (run / CHOICES).is_file():
        raise InvalidConfigError(f"--run {os.fspath(run_dir)!r}: no config.json and {CHOICES} (a train.lasa_multi run)")
    cfg = MultiTaskConfig.from_dict(read_json(run / "config.json"))
    if cfg.run.model != "esl":
        raise InvalidConfigError(f"--run {os.fspath(run_dir)!r}: model {cfg.run.model!r}; the warm start is the ESL's")
    rec = read_json(run / CHOICES)
    return chosen_config(cfg, rec), rec


def train_model(cfg: MultiTaskConfig, data: mtt.MultiTaskData, store: CheckpointStore, log: Log = print,
                tb=None, tag: str = "train", on_warm_start: Callable | None = None):
    """(graphdef, trainable, fixed) after training (or the ESN ridge fit), resuming from ``store``.

    ``tb``: a :class:`~esl_mjx.run.tensorboard.ScalarLog`; loss, lr, grad_norm and clipped go to
    ``<tag>/...``, written at each checkpoint so that a resumed run logs every step once.
    ``on_warm_start(graphdef, trainable, fixed)`` is called once, right after the ESL's ridge warm
    start (to score it beside the final model).
    """
    run = cfg.run
    graphdef, trainable, fixed = mt.init_multitask(cfg)
    if run.model == "esn":
        model = mtt.fit_esn(nnx.merge(graphdef, trainable, fixed), data, run.readout.ridge, run.data.input_noise,
                            run.data.noise_from_window, seed=run.seed)
        return (*nnx.split(model, nnx.Param, ...),)
    state = init_train_state(run, trainable)
    adopt_old_checkpoint(store.directory.parent, store, state)
    start, saved = store.restore_newest_valid(state)  # a damaged newest one is set aside: the older one
    if start is not None:
        state = saved
        log(f"resumed from step {start}")
    elif run.readout.warm_start:
        state = _warm_start(cfg, data, graphdef, trainable, fixed, log)
        store.save(0, state)
        if on_warm_start is not None:
            on_warm_start(graphdef, state.trainable, fixed)
    step_fn = jax.jit(mtt.make_train_step(graphdef, cfg, with_metrics=True))
    t0 = time.time()
    for i in range(int(state.step), run.optimiser.steps):
        state, m = step_fn(state, fixed, data.inputs, data.targets, data.images)
        loss = m["loss"]
        if cfg.refit_every and (i + 1) % cfg.refit_every == 0:  # before the checkpoint: a resume starts refitted
            state = mtt.refit_state(state, graphdef, fixed, cfg, data, run.readout.ridge)
        if tb is not None:  # device scalars: read back at checkpoints and log lines only
            tb.add(i + 1, m, prefix=tag)
        if (i + 1) % run.checkpoint_every == 0 or i + 1 == run.optimiser.steps:
            store.save(i + 1, state)
            if tb is not None:
                tb.flush()
        if i % 100 == 0 or i + 1 == run.optimiser.steps:
            log(f"step {i + 1}/{run.optimiser.steps} loss {float(loss):.5f} ({time.time() - t0:.0f} s)")
    return graphdef, state.trainable, fixed


def _per_shape(shapes, values) -> dict[str, float]:
    return {s: float(np.mean(v)) for s, v in zip(shapes, values)}


def _train(cfg: MultiTaskConfig, data, wd: pathlib.Path, subdir: str, log: Log, tb, tag: str, on_warm_start=None):
    store = CheckpointStore(wd, subdir=subdir)
    try:
        return train_model(cfg, data, store, log, tb, tag, on_warm_start)
    finally:
        store.close()


def _score_warm_start(cfg: MultiTaskConfig, data: mtt.MultiTaskData, scored: np.ndarray | None, path: pathlib.Path):
    """A hook for :func:`train_model`: writes the warm start's Fréchet on its training demos and,
    if ``scored`` (S, D, T, 2) is given, on those held-out demos (reported, never used to choose)."""
    def hook(graphdef, trainable, fixed):
        policy = mt.make_multitask_policy(cfg, graphdef)
        params = make_params(cfg.run.model, graphdef, trainable, fixed, data.norm, data.images)
        record = {"ridge": cfg.run.readout.ridge, "frechet_mean": float(
            evaluate_drawings(policy, params, mtt.training_demos(data), cfg.shapes)["frechet"].mean())}
        if scored is not None:
            held = evaluate_drawings(policy, params, scored, cfg.shapes)
            record["heldout_frechet_mean"] = float(held["frechet"].mean())
        write_json(path, record)
    return hook


def train_and_evaluate(cfg: MultiTaskConfig, workdir: str | os.PathLike, log: Log = print) -> dict:
    """Trains (resumably), draws the scored demos of every shape closed-loop, writes metrics and
    rollouts; returns the metrics. Another run's ``workdir`` is refused before any compute."""
    if cfg.run.protocol == "heldout" and cfg.run.fold is None:
        return _every_fold(cfg, workdir, log)
    return _one_run(cfg, workdir, log)[0]


def _label(cfg: MultiTaskConfig) -> str:
    run = cfg.run
    return "" if run.protocol == "train" else f" heldout {'(7 folds)' if run.fold is None else f'fold {run.fold}'}"


def _one_run(cfg: MultiTaskConfig, workdir: str | os.PathLike, log: Log) -> tuple[dict, dict]:
    """(metrics, rollout arrays) of one training set: the train protocol or one held-out fold."""
    wd = prepare_run_dir(workdir, cfg)
    with ScalarLog(wd) as tb:
        metrics, arrays = _train_and_draw(cfg, wd, log, tb)
    write_npz(wd / ROLLOUTS, **arrays)
    write_json(wd / METRICS, metrics)
    log(f"{metrics['model']} on {len(cfg.shapes)} shapes{_label(cfg)}: Fréchet {metrics['frechet_mean']:.3f}, "
        f"held-out {metrics['heldout_frechet_mean']}, latency {metrics['latency_ms']:.2f} ms")
    return metrics, arrays


def _every_fold(cfg: MultiTaskConfig, workdir: str | os.PathLike, log: Log) -> dict:
    """Leave-one-out over the 7 demos: fold k in ``workdir/folds/k``, then the mean over folds."""
    wd = prepare_run_dir(workdir, cfg)
    runs = [_one_run(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, fold=k)), wd / "folds" / str(k), log)
            for k in range(N_DEMOS)]
    metrics = fold_mean([m for m, _ in runs])
    arrays = {name: np.concatenate([a[name] for _, a in runs]) for name in runs[0][1]}  # demo k from fold k
    write_npz(wd / ROLLOUTS, **arrays)
    write_json(wd / METRICS, metrics)
    log(f"{metrics['model']} on {len(cfg.shapes)} shapes{_label(cfg)}: Fréchet {metrics['frechet_mean']:.3f} "
        f"(folds {', '.join(f'{v:.2f}' for v in metrics['heldout_frechet_per_fold'])}), "
        f"latency {metrics['latency_ms']:.2f} ms")
    return metrics


def _mean(values: list):
    """The mean of numbers, or key by key of dicts of numbers (lists dropped; None where every fold
    has None, else the mean over the folds that have a number)."""
    if isinstance(values[0], dict):
        return {k: _mean([v[k] for v in values]) for k in values[0] if not isinstance(values[0][k], list)}
    numbers = [v for v in values if v is not None]
    return float(np.mean(numbers)) if numbers else None


_LABELS = ("model", "shapes", "seed", "protocol", "device", "latency")
# kept as lists, one per fold
_PER_FOLD = ("ridge_selection", "bptt", "ridge", "steps", "bptt_steps", "lr_peak", "reservoir", "reservoir_selection")


def fold_mean(folds: list[dict]) -> dict:
    """The metrics of the 7 folds of a held-out run: numbers (and dicts of numbers) averaged over the
    folds, ``frechet_per_demo`` (S, 7) with column k fold k's, latency the median, times summed; each
    fold's choices (λ and its record, the BPTT recipe and steps) as ``<key>_per_fold`` lists."""
    m0 = folds[0]
    out = {k: m0[k] for k in _LABELS}
    for k, v in m0.items():
        if k in _PER_FOLD:
            out[f"{k}_per_fold"] = [m.get(k) for m in folds]
        elif k not in out and not isinstance(v, (str, list)) and k not in ("latency_ms", "train_seconds",
                                                                             "total_seconds"):
            out[k] = _mean([m[k] for m in folds])
    out.update(fold=None, scored_demos=[m["fold"] for m in folds],
               frechet_per_demo=np.concatenate([m["frechet_per_demo"] for m in folds], axis=1).tolist(),
               heldout_frechet_per_fold=[m["frechet_mean"] for m in folds],
               latency_ms=float(np.median([m["latency_ms"] for m in folds])),
               train_seconds=float(sum(m["train_seconds"] for m in folds)),
               total_seconds=float(sum(m["total_seconds"] for m in folds)))
    out["heldout_frechet_mean"], out["heldout_per_shape"] = out["frechet_mean"], out["per_shape"]
    return out


def _train_and_draw(cfg: MultiTaskConfig, wd: pathlib.Path, log: Log, tb) -> tuple[dict, dict]:
    """(metrics, rollout arrays) of the model on its scored demos and, with the train protocol and
    ``cfg.heldout``, of the legacy leave-demo-6-out model."""
    run, t0 = cfg.run, time.time()
    train_idx, scored_idx = split(run.protocol, run.fold)
    fold = run.protocol == "heldout"
    data = mtt.prepare_data(cfg, train_idx=train_idx if fold else None)
    scored = data.demos[:, list(scored_idx)]  # (S, D, T, 2)
    fit_cfg, choices = choose(cfg, data, wd / CHOICES, log)
    graphdef, trainable, fixed = _train(fit_cfg, data, wd, CHECKPOINTS, log, tb, "train",
                                        _score_warm_start(fit_cfg, data, scored if fold else None, wd / WARM_START))
    train_s = time.time() - t0
    policy = mt.make_multitask_policy(cfg, graphdef)
    params = make_params(run.model, graphdef, trainable, fixed, data.norm, data.images)
    ev = evaluate_drawings(policy, params, scored, cfg.shapes, run.evaluation.noise_scales, run.evaluation.noise_repeats,
                           run.seed)
    lat = drawing_latency_ms(policy, run.model, graphdef, trainable, fixed, data.norm, data.images[:1],
                             jnp.asarray(data.demos[0, 0, 0]), run.evaluation.latency_repeats)
    arrays = {f"pred_{s}": ev["pred"][i] for i, s in enumerate(cfg.shapes)}
    arrays.update({f"demo_{s}": scored[i] for i, s in enumerate(cfg.shapes)})
    held = ev if fold else None  # a fold's scored demo is its held-out one
    if not fold and cfg.heldout:  # legacy: train on demos 0-5, draw demo 6 from its start
        hdata = mtt.prepare_data(cfg, heldout=True)
        hcfg = choose(cfg, hdata, wd / CHOICES_HELDOUT, log)[0]
        hg, ht, hf = _train(hcfg, hdata, wd, HELDOUT_CHECKPOINTS, log, tb, "heldout",
                            _score_warm_start(hcfg, hdata, data.demos[:, 6:7], wd / WARM_START_HELDOUT))
        hparams = make_params(run.model, hg, ht, hf, hdata.norm, hdata.images)
        held = evaluate_drawings(mt.make_multitask_policy(cfg, hg), hparams, data.demos[:, 6:7], cfg.shapes)
        arrays.update({f"heldout_pred_{s}": held["pred"][i, 0] for i, s in enumerate(cfg.shapes)})
    metrics = {
        "model": run.model, "shapes": list(cfg.shapes), "seed": run.seed, "steps": fit_cfg.run.optimiser.steps,
        "protocol": run.protocol, "fold": run.fold, "scored_demos": list(scored_idx),
        "frechet_mean": float(ev["frechet"].mean()), "frechet_per_demo": ev["frechet"].tolist(),
        "per_shape": _per_shape(cfg.shapes, ev["frechet"]),
        "jerk_mean": float(ev["jerk"].mean()), "dtw_velocity_mean": float(ev["dtw_velocity"].mean()),
        "latency_ms": lat["median_ms"], "latency": lat, "device": jax.devices()[0].device_kind,
        "noise_sweep": ev["noise_sweep"],
        "heldout_frechet_mean": None if held is None else float(held["frechet"].mean()),
        "heldout_per_shape": None if held is None else _per_shape(cfg.shapes, held["frechet"]),
        "heldout_frechet_per_fold": [float(ev["frechet"].mean())] if fold else None,
        "start_perturbation": start_perturbation(policy, params, scored, run.evaluation.start_radii,
                                                 run.evaluation.start_angles) if run.evaluation.start_radii else None,
        "convergence": convergence(policy, params, scored, run.evaluation.convergence_tol),
        "push": push_metrics(policy, params, scored, run.evaluation.push_radii,
                             n_angles=run.evaluation.push_angles) if run.evaluation.push_radii else None,
    }
    if fold:  # the same model on the demos it trained on, beside the held-out one
        on_train = evaluate_drawings(policy, params, mtt.training_demos(data), cfg.shapes)
        metrics["training_demos_frechet_mean"] = float(on_train["frechet"].mean())
    for name, key in ((WARM_START, "frechet_mean"), (WARM_START, "heldout_frechet_mean"),
                      (WARM_START_HELDOUT, "heldout_frechet_mean")):
        if (wd / name).is_file() and key in (ws := read_json(wd / name)):
            metrics["warm_start_frechet" if key == "frechet_mean" else "warm_start_heldout_frechet"] = ws[key]
    if "warm_start_frechet" in metrics:  # the warm start on the demos the final model is scored on
        metrics["warm_start_scored_frechet"] = metrics["warm_start_heldout_frechet" if fold else "warm_start_frechet"]
    metrics.update(ridge=choices["ridge"], ridge_selection=choices.get("ridge_selection"), bptt=choices["bptt"],
                   reservoir=None if run.model in ("ff", "ff_ens") else {k: getattr(fit_cfg.run.reservoir, k)
                                                                         for k in RESERVOIR_KEYS},
                   reservoir_selection=choices.get("reservoir_selection"),
                   bptt_steps=fit_cfg.run.optimiser.steps if run.model != "esn" else 0,
                   lr_peak=fit_cfg.run.optimiser.lr_peak,
                   train_seconds=train_s, total_seconds=time.time() - t0)
    for name in ("frechet_mean", "heldout_frechet_mean", "latency_ms"):
        if metrics[name] is not None:
            tb.write(fit_cfg.run.optimiser.steps, {name: metrics[name]}, prefix="eval")
    return metrics, arrays
