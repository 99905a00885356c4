"""One sim run from config to scores on the arm: ``train_and_evaluate(config, workdir)`` (``train.sim``).

``kinematic``: the policy trains on the LASA windows (:func:`esl_mjx.learn.pipeline.train_and_evaluate`,
Alg. 1) in the run's ``lasa/`` sub-run. ``end_to_end``: it fine-tunes ``config.init_run`` (or trains
from scratch) through the closed loop on the arm: the loss of :mod:`esl_mjx.sim.training`, BPTT
through MJX + IK + reservoir, AdamW + global-norm clipping, the batch of arms sharded over every
device (:mod:`esl_mjx.sim.data_parallel`), resumable, the best parameters kept
(:mod:`esl_mjx.sim.selection`). Either way the policy is then scored on the arm
(:mod:`esl_mjx.sim.evaluation`) and ``metrics.json`` written (layout: :mod:`esl_mjx.sim.run_dir`).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.errors import ArchitectureMismatchError, InvalidConfigError
from esl_mjx.learn.run_dir import checkpoint_tree, load_policy, read_policy_config
from esl_mjx.learn.protocol import split
from esl_mjx.learn.training import TrainState, init_train_state, make_optimizer, make_schedule, scale_by_module, train_only
from esl_mjx.models.policy import Params, Policy
from esl_mjx.learn.policies import init_policy
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import LASA_SUBRUN
from esl_mjx.run.tensorboard import ScalarLog
from esl_mjx.sim.closed_loop import sim_queries
from esl_mjx.sim.config import SimConfig
from esl_mjx.sim.data_parallel import (check_batch, make_mesh, maybe_initialize_distributed, peak_memory_gb,
                                       replicate, shard_batch)
from esl_mjx.sim.evaluation import evaluate_policy
from esl_mjx.sim.history import TrainHistory
from esl_mjx.sim.programs import SimPrograms
from esl_mjx.sim.run_dir import HISTORY, prepare_run_dir, write_metrics
from esl_mjx.sim.selection import Selection
from esl_mjx.sim.step_log import StepLog
from esl_mjx.sim.training import NOISE_STREAM, make_batch

__all__ = ["train_and_evaluate", "preflight", "resolve_run", "demo_split", "train_kinematic", "start_policy", "sim_optimizer",
           "resume", "stop_now", "train_end_to_end", "run_metrics", "schedule_run"]

VALIDATION_STREAM = 99  # fold_in(key(seed), 99): the fixed validation batch of select_batch


def train_and_evaluate(config: SimConfig, workdir: str | os.PathLike, *, writer: Any = None,
                       programs: SimPrograms | None = None, progress: bool = True) -> dict[str, Any]:
    """Trains (or resumes) ``config`` in ``workdir``, scores it on the arm, writes ``metrics.json``.

    ``programs`` (built once by the caller) shares compiled programs between runs; without it one
    is built on ``writer``, by default :func:`esl_mjx.sim.writer.build_writer` of ``config.model_xml`` and
    ``config.writer_overrides``.
    """
    from esl_mjx.sim.writer import build_writer

    maybe_initialize_distributed()
    if programs is None:
        programs = SimPrograms(writer if writer is not None else build_writer(config.model_xml, **config.writer_overrides))
    if config.mode == "end_to_end":
        check_batch(config.batch, make_mesh())  # before any compute
    config = resolve_run(config)
    wd = prepare_run_dir(workdir, config)
    out = train_kinematic(config, wd, progress) if config.mode == "kinematic" else \
        train_end_to_end(config, wd, programs, progress)
    data = out["data"]
    scores = evaluate_policy(out["policy"], out["params"], out["cfg"], programs, demo_split(config, data)[1], data.dt,
                             config.eval_noise, config.eval_repeats, config.eval_len, config.seed)
    metrics = run_metrics(config, out, scores)
    with ScalarLog(wd) as tb:  # eval/frechet_mean (σ = 0) and eval/frechet_mean_noise_<σ>, at the last step
        tb.write(out["steps"], {("frechet_mean" if float(k) == 0 else f"frechet_mean_noise_{k}"): v["frechet_mean"]
                                for k, v in scores.items() if v["frechet_mean"] is not None}, prefix="eval")
    write_metrics(wd, metrics)
    return metrics


def preflight(configs: list[SimConfig]) -> None:
    """What would fail mid-run, refused before any folder is made: a drawing longer than the demos,
    an end-to-end batch (or fixed selection batch) that does not split over the devices."""
    for cfg in configs:
        cfg.check_drawing(lasa.load(cfg.shape).pos.shape[1])
        if cfg.mode == "end_to_end":
            mesh = make_mesh()
            check_batch(cfg.batch, mesh)
            if cfg.select_batch:
                check_batch(cfg.select_batch, mesh, "select batch")


def resolve_run(config: SimConfig) -> SimConfig:
    """``config`` with ``run`` = the config of the policy it fine-tunes (``init_run``, end to end),
    checked before any compute against the model, shape and seed asked for."""
    if config.mode != "end_to_end" or not config.init_run:
        return config
    init, where = read_policy_config(config.init_run), repr(config.init_run)
    if init.model != config.model:
        raise ArchitectureMismatchError(f"{where} holds a {init.model!r} run, not {config.model!r}")
    if lasa.resolve_name(init.shape) != lasa.resolve_name(config.shape):
        raise InvalidConfigError(f"--init-run {where} was trained on {init.shape!r}, not "
                                 f"{lasa.resolve_name(config.shape)!r}")
    if init.seed != config.seed:  # the run's one seed: its policy's fixed parts and its arms' noise keys
        raise InvalidConfigError(f"--init-run {where} was trained with seed {init.seed}, not {config.seed}")
    return dataclasses.replace(config, run=init)


def demo_split(config: SimConfig, data: lasa.LasaShape) -> tuple[np.ndarray, np.ndarray]:
    """``(training demos, scored demos)`` of a sim run, by its policy's protocol (:mod:`esl_mjx.learn.protocol`):
    the train protocol trains on and scores all 7; a held-out fold trains, fits its normaliser and selects
    on the other 6 and is scored on demo ``fold`` alone (the sim study)."""
    train_idx, scored_idx = split(config.run.protocol, config.run.fold, data.pos.shape[0])
    return data.pos[list(train_idx)], data.pos[list(scored_idx)]


def train_kinematic(config: SimConfig, wd: pathlib.Path, progress: bool) -> dict[str, Any]:
    """The LASA training of ``config.run`` in ``wd/lasa`` (resumable), and its policy."""
    from esl_mjx.learn.pipeline import train_and_evaluate as train_lasa

    t0 = time.perf_counter()
    lasa_metrics = train_lasa(config.run, wd / LASA_SUBRUN, progress=progress)
    policy, params, rcfg = load_policy(wd)
    return dict(policy=policy, params=params, cfg=rcfg, data=lasa.load(config.shape), loss_history=[],
                diverged_arms=0, train_seconds=time.perf_counter() - t0, steps=lasa_metrics["steps"],
                lasa_frechet=lasa_metrics.get("frechet_mean"))


def start_policy(config: SimConfig, data: lasa.LasaShape) -> tuple[Policy, Params]:
    """The policy to fine-tune: ``config.init_run``'s trained one, or a fresh one of ``config.run``."""
    if config.init_run:
        policy, params, _ = load_policy(config.init_run, expect_model=config.model)
        return policy, params
    policy, params, _ = init_policy(config.run, fit_normaliser(demo_split(config, data)[0]))
    return policy, params


def sim_optimizer(config: SimConfig, trainable) -> optax.GradientTransformation:
    """AdamW after global-norm clipping, warmup 1e-2 x peak -> ``lr_peak`` -> cosine to ``lr_floor``
    over the remaining steps, on ``config.train_modules`` only (all when empty), each module's update
    times its ``config.lr_scale`` factor."""
    tx = train_only(make_optimizer(schedule_run(config)), trainable, config.train_modules)
    scales = config.module_lr_scales
    return optax.chain(tx, scale_by_module(scales)) if scales else tx


def schedule_run(config: SimConfig):
    """``config.run`` with the sim's optimiser knobs: what :func:`sim_optimizer` (and ``train/lr``) use."""
    opt = dataclasses.replace(config.run.optimiser, lr_init=config.lr_peak * 1e-2, lr_peak=config.lr_peak,
                              lr_end=config.lr_floor, warmup_steps=config.warmup_steps,
                              decay_steps=max(config.steps - config.warmup_steps, 1), weight_decay=config.weight_decay,
                              clip_norm=config.clip_norm)
    return dataclasses.replace(config.run, optimiser=opt)


def resume(store: CheckpointStore, state: TrainState, params: Params) -> tuple[TrainState, Params]:
    """The newest valid checkpoint's state and normaliser, or ``(state, params)`` as given; a damaged
    newest checkpoint is reported, set aside, and an older one used."""
    _, saved = store.restore_newest_valid(checkpoint_tree(state, params["norm"]))
    if saved is None:
        return state, params
    return saved["state"], {**params, "norm": saved["norm"]}


def stop_now(config: SimConfig, step: int, start: int, t_loop: float) -> bool:
    """Whether ``step`` must not start: ``time_budget`` seconds of steps have run since the first
    (compiling) one, or the clock passed ``deadline``. The first step of a process always runs."""
    over_budget = config.time_budget and step > start + 1 and time.perf_counter() - t_loop > config.time_budget
    return bool(over_budget or (config.deadline and step > start and time.time() > config.deadline))


def train_end_to_end(config: SimConfig, wd: pathlib.Path, programs: SimPrograms, progress: bool) -> dict[str, Any]:
    """Fine-tunes through the arm for ``config.steps`` steps (resuming in ``wd``); the kept policy."""
    mesh, data = make_mesh(), lasa.load(config.shape)
    train_pos, _ = demo_split(config, data)  # a held-out demo is never drawn in training or selection
    policy, params = start_policy(config, data)
    tx = sim_optimizer(config, params["trainable"])
    queries = sim_queries(config.points, policy.stride)
    setup = programs.train_setup(config, policy, tx, queries)
    store = CheckpointStore(wd)
    state, params = resume(store, init_train_state(config.run, params["trainable"], tx, NOISE_STREAM), params)
    template = checkpoint_tree(state, params["norm"])
    shared = replicate({"fixed": params["fixed"], "norm": params["norm"]}, mesh)
    wparams = replicate(programs.writer.params(qpos_noise=config.noise, ctrl_noise=config.ctrl_noise), mesh)
    state = replicate(state, mesh)
    stride = policy.stride if config.segments else None
    if config.select_batch:  # one fixed batch (its key is the seed's, not the step's) scores every candidate
        val_key = jax.random.fold_in(jax.random.key(config.seed), VALIDATION_STREAM)
        val_batch = shard_batch(make_batch(train_pos, config.select_batch, config.points, val_key, stride), mesh)
    start, arm_steps = int(state.step), config.batch * queries * policy.stride
    log = StepLog(wd, f"e2e {config.model} {data.name} seed {config.seed}", start, config.steps, progress)
    lr = make_schedule(schedule_run(config))  # the base rate of update i (train/lr)
    t0, step_seconds = time.perf_counter(), []
    history = TrainHistory.resume(wd / HISTORY, start)  # the steps before ``start`` ran in an earlier process
    selection = Selection(config, wd, history.best)

    def save_all(step: int) -> None:  # best parameters, then the history, then the training checkpoint
        selection.save(state, params["norm"])
        history.best = selection.best
        history.save(wd / HISTORY, step)
        store.save(step, checkpoint_tree(state, params["norm"]))

    t_loop = time.perf_counter()  # reset after the first step (below)
    for i in log.steps:
        if i == start + 1:
            t_loop = time.perf_counter()  # the budget counts from after the first (compiling) step
        if stop_now(config, i, start, t_loop):
            print(f"time budget/deadline reached after {i} steps: stopping (resumable)", flush=True)
            if store.latest_step() != i:  # step i may have just been checkpointed on schedule
                save_all(i)
            break
        key = jax.random.fold_in(jax.random.wrap_key_data(np.asarray(state.key)), i)
        batch = shard_batch(make_batch(train_pos, config.batch, config.points, key, stride), mesh)
        # The parameters before this step's update compete; copied, since the step donates the state.
        is_candidate = selection.is_candidate(i)
        before = jax.tree.map(jnp.copy, state.trainable) if is_candidate else None
        scored = None  # the metrics that score the candidate
        if is_candidate and config.select_batch:
            _, vm = programs.batch_loss(state.trainable, shared, wparams, val_batch, setup=setup)
            scored = {k: float(v) for k, v in vm.items()}
            log.candidate(i, scored)
        ts = time.perf_counter()
        state, m = programs.train_step(state, shared, wparams, batch, setup=setup)
        m = {k: float(v) for k, v in m.items()}  # waits for the step
        step_seconds.append(time.perf_counter() - ts)  # the first one includes compilation
        selection.consider(i, m if is_candidate and not config.select_batch else scored, before)
        m = history.record(m, config.clip_norm)
        log.step(i, {**m, "lr": float(lr(i))}, step_seconds[-1], arm_steps, sum(history.diverged_arms))
        if (i + 1) % config.checkpoint_every == 0 or i + 1 == config.steps:
            save_all(i + 1)
    if store.latest_step() is None:
        store.save(0, checkpoint_tree(state, params["norm"]))
    store.close()
    log.close()
    trainable = selection.kept(template, state.trainable)
    return dict(policy=policy, params={**params, "trainable": jax.device_get(trainable)}, cfg=config.run, data=data,
                loss_history=history.loss, diverged_arms=sum(history.diverged_arms),
                clipped_steps=sum(history.clipped), train_seconds=time.perf_counter() - t0, steps=int(state.step),
                best=selection.best, step_seconds=step_seconds, peak_memory_gb=peak_memory_gb())


def run_metrics(config: SimConfig, out: dict[str, Any], scores: dict) -> dict[str, Any]:
    """``metrics.json`` of a run: what it trained (``out`` of a train_* function) and its scores on the arm."""
    return dict(model=config.model, mode=config.mode, shape=out["data"].name, seed=config.seed, batch=config.batch,
                noise=config.noise, points=config.points, steps=out["steps"], train_seconds=out["train_seconds"],
                loss_history=out["loss_history"], diverged_arms=out["diverged_arms"],
                clipped_steps=out.get("clipped_steps", 0), eval=scores, selected=out.get("best"),
                step_seconds=out.get("step_seconds"), peak_memory_gb=out.get("peak_memory_gb"),
                **({"lasa_frechet": out["lasa_frechet"]} if "lasa_frechet" in out else {}))
