"""One run from config to outputs: ``train_and_evaluate(config, workdir)``.

Loads the shape, splits its demos by the config's protocol (:mod:`esl_mjx.learn.protocol`),
fits the normaliser and windows on the training demos, trains (ESL, FF, FF+Ens: gradient
steps with checkpoints every ``checkpoint_every`` steps, resumed on rerun; ESN: the
closed-form ridge readout), then evaluates closed loop on the scored demos and writes,
atomically, ``metrics.json`` and ``rollouts.npz`` (``pred`` (D, T', 2), ``demo`` (D, 1000, 2)
of the scored demos). A held-out run without a fold trains every fold in ``folds/<k>/`` (each
its own resumable run) and reports their mean.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx
from tqdm import tqdm

from esl_mjx.data import lasa
from esl_mjx.run.atomic_write import write_json, write_npz
from esl_mjx.run.run_dir import read_json
from esl_mjx.learn.run_dir import checkpoint_tree, prepare_run_dir
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.models.esn import fit_readout, fit_readout_path, set_readout
from esl_mjx.learn.evaluation import evaluate, evaluate_as_configured
from esl_mjx.learn.protocol import N_DEMOS, split
from esl_mjx.learn.ridge_selection import select_ridge
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.config import NOISE_COPIES, RunConfig
from esl_mjx.learn.step_selection import RECORD as SELECTION_RECORD, StepSelection
from esl_mjx.learn.training import init_train_state, make_train_step
from esl_mjx.run.tensorboard import ScalarLog
from esl_mjx.data.windows import fit_normaliser, noisy_copies, normalise

__all__ = ["train_and_evaluate", "ridge_rows", "fit_esn_readout", "fit_esn_readouts"]


def ridge_rows(cfg: RunConfig, inputs, targets) -> tuple[jax.Array, jax.Array]:
    """The windows a ridge fit of ``cfg`` sees: the training windows, ``NOISE_COPIES`` noisy copies at
    ``data.input_noise`` and, with ``data.extra_noise`` > 0, as many more at that std (a noise stream of
    their own), all with clean targets (:func:`esl_mjx.data.windows.noisy_copies`)."""
    d = cfg.data
    x, y = noisy_copies(inputs, targets, d.input_noise, d.noise_from_window, NOISE_COPIES, cfg.seed)
    if d.extra_noise > 0:
        xe, ye = noisy_copies(inputs, targets, d.extra_noise, d.noise_from_window, NOISE_COPIES, cfg.seed, stream=1)
        x, y = jnp.concatenate([x, xe[inputs.shape[0]:]]), jnp.concatenate([y, ye[targets.shape[0]:]])
    return x, y


def fit_esn_readout(cfg: RunConfig, graphdef, params, inputs, targets) -> nnx.State:
    """Ridge readout on teacher-forced states; with ``input_noise``, on noisy copies too.

    Fits ``readout.linear`` of the model in ``params``: the ESN's readout, or the linear path of
    an ESL with ``readout.kind="linear+mlp"`` (its f_θ and MLP branch are 0 at init, so the states
    are the ESN's); returns the whole trainable state. ``params`` is left untouched: the fit runs
    on a copy (``nnx.merge`` without ``copy=True`` would share the Variables, so fitting several λ
    in turn would rewrite the earlier results and ``params["trainable"]`` itself).
    """
    model = nnx.merge(graphdef, params["trainable"], params["fixed"], copy=True)
    inputs, targets = ridge_rows(cfg, inputs, targets)
    fit_readout(model, inputs, targets, cfg.readout.ridge, cfg.readout.washout)
    return nnx.split(model, nnx.Param, ...)[1]


def fit_esn_readouts(cfg: RunConfig, graphdef, params, inputs, targets, lams) -> list[nnx.State]:
    """:func:`fit_esn_readout` at every λ of ``lams`` (``cfg.readout.ridge`` unused): the same states, noisy
    copies and numbers, from one harvest and one Gram matrix (:func:`~esl_mjx.models.esn.fit_readout_path`).
    Each returned state is its own (a later fit does not rewrite it)."""
    inputs, targets = ridge_rows(cfg, inputs, targets)
    fits = fit_readout_path(nnx.merge(graphdef, params["trainable"], params["fixed"]), inputs, targets, lams,
                            cfg.readout.washout)
    out = []
    for w, b in fits:  # a fresh copy per λ: nnx.split shares the Variables a later set_readout would rewrite
        model = nnx.merge(graphdef, params["trainable"], params["fixed"], copy=True)
        out.append(nnx.split(set_readout(model, w, b), nnx.Param, ...)[1])
    return out


def train_and_evaluate(cfg: RunConfig, workdir: str | os.PathLike, progress: bool = True) -> dict[str, Any]:
    """Trains (or resumes) ``cfg`` in ``workdir``, evaluates, writes outputs; returns the metrics."""
    if cfg.protocol == "heldout" and cfg.fold is None:
        return _every_fold(cfg, workdir, progress)
    return _one_run(cfg, workdir, progress)["metrics"]


def _every_fold(cfg: RunConfig, workdir: str | os.PathLike, progress: bool) -> dict[str, Any]:
    """Leave-one-out over the 7 demos: fold k in ``workdir/folds/k``, then the mean over folds."""
    wd = prepare_run_dir(workdir, cfg)
    runs = [_one_run(dataclasses.replace(cfg, fold=k), wd / "folds" / str(k), progress) for k in range(N_DEMOS)]
    folds = [r["metrics"] for r in runs]
    metrics = fold_mean(folds)
    metrics.update(fold=None, frechet_per_demo=[m["frechet_mean"] for m in folds],
                   heldout_frechet_per_fold=[m["frechet_mean"] for m in folds], steps_per_fold=[m["steps"] for m in folds])
    write_json(wd / "metrics.json", metrics)
    write_npz(wd / "rollouts.npz", pred=np.concatenate([r["pred"] for r in runs]),
              demo=np.concatenate([r["demo"] for r in runs]))
    return metrics


def _mean(values: list) -> Any:
    """The mean of numbers, or key by key of dicts of numbers (None where any fold has None)."""
    if isinstance(values[0], dict):
        return {k: _mean([v[k] for v in values]) for k in values[0] if not isinstance(values[0][k], list)}
    if any(v is None for v in values):
        return None
    return float(np.mean(values))


def fold_mean(folds: list[dict[str, Any]]) -> dict[str, Any]:
    """The metrics of a run over several folds: numbers (and dicts of numbers) averaged over the
    folds, latency their median, times and clip counts summed, labels kept."""
    m0 = folds[0]
    out = {k: m0[k] for k in ("model", "shape", "seed", "protocol", "device", "n_queries", "points")}
    out["fold"] = None
    for k, v in m0.items():
        if k in out or isinstance(v, (str, list)) or k in ("latency_ms", "train_seconds", "steps", "clipped_steps", "bptt"):
            continue
        out[k] = _mean([m[k] for m in folds])
    out["latency_ms"] = float(np.median([m["latency_ms"] for m in folds]))
    out["train_seconds"] = float(sum(m["train_seconds"] for m in folds))
    out["steps"], out["clipped_steps"] = m0["steps"], int(sum(m["clipped_steps"] for m in folds))
    if "bptt" in m0:  # one recipe for every fold; a step selection is each fold's own
        out["bptt"] = {k: v for k, v in m0["bptt"].items() if k != "selection"}
        if "selection" in m0["bptt"]:
            out["bptt"]["selection_per_fold"] = [m["bptt"]["selection"] for m in folds]
    return out


def _one_run(cfg: RunConfig, workdir: str | os.PathLike, progress: bool) -> dict[str, Any]:
    """One training set and its scored demos (the train protocol, or one held-out fold)."""
    wd = prepare_run_dir(workdir, cfg)
    data = lasa.load(cfg.shape)
    train_idx, scored_idx = split(cfg.protocol, cfg.fold, data.pos.shape[0])
    train_pos, scored_pos = data.pos[list(train_idx)], data.pos[list(scored_idx)]
    norm = fit_normaliser(train_pos)
    win = cfg.windows(normalise(jnp.asarray(train_pos, jnp.float32), norm))
    policy, params, graphdef = init_policy(cfg, norm)
    state = init_train_state(cfg, params["trainable"])
    store = CheckpointStore(wd)
    tb = ScalarLog(wd)  # train/* per step, flushed at checkpoints; eval/frechet_mean at the end
    t0 = time.perf_counter()
    _, saved = store.restore_newest_valid(checkpoint_tree(state, norm))  # a damaged newest one: fall back
    if saved is not None:
        state = saved["state"]
    clipped_steps = 0  # gradient steps whose global norm clip_by_global_norm scaled down
    if cfg.model == "esn" or (cfg.readout.warm_start and store.latest_step() is None):
        if store.latest_step() is None:  # the ESN's readout, or an ESL's warm start: a ridge fit of g_θ's linear path
            fits = {"n": 0, "s": 0.0}  # the ridge fits' share of the selection's time (NumPy: synchronous)

            def fit(c, w, lams):
                t = time.perf_counter()
                out = fit_esn_readouts(c, graphdef, params, w.inputs, w.targets, lams)
                fits.update(n=fits["n"] + 1, s=fits["s"] + time.perf_counter() - t)
                return out
            t_sel = time.perf_counter()
            lam, trainable, record = select_ridge(
                cfg, fit, lambda pos: cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm)),
                policy, params, train_pos, data.dt, cfg.readout.ridge_selection)
            record["seconds"] = {"selection": time.perf_counter() - t_sel, "ridge_fits": fits["s"],
                                 "fits": fits["n"]}
            state = init_train_state(cfg, trainable)
            store.save(0, checkpoint_tree(state, norm))
            if cfg.readout.warm_start:
                r0, _ = evaluate(policy, {**params, "trainable": trainable}, train_pos, data.dt, noise_scales=(),
                                 latency_repeats=1, seed=cfg.seed)
                record["frechet_mean"] = r0["frechet_mean"]
                if cfg.protocol == "heldout":  # reported beside the final score (never used to choose)
                    r_s, _ = evaluate(policy, {**params, "trainable": trainable}, scored_pos, data.dt, noise_scales=(),
                                      latency_repeats=1, seed=cfg.seed)
                    record["heldout_frechet_mean"] = r_s["frechet_mean"]
            write_json(wd / ("warm_start.json" if cfg.readout.warm_start else "ridge.json"), record)
    if cfg.model != "esn":
        step_cfg, project = cfg, (lambda st: st)
        if cfg.bptt.objective == "inner_folds":  # the warm start's λ, and the linear path refitted to each saved drive
            lam = read_json(wd / "warm_start.json")["ridge"]
            step_cfg = dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=lam))

            def project(st):
                return st._replace(trainable=fit_esn_readout(step_cfg, graphdef, {**params, "trainable": st.trainable},
                                                             win.inputs, win.targets))
        step_fn = jax.jit(make_train_step(graphdef, step_cfg), donate_argnums=0)
        start = int(state.step)
        fit_win, selection = win, None
        if cfg.bptt.selection == "inner_demo":  # the last training demo scores candidates; the objective skips it
            fit_win = cfg.windows(normalise(jnp.asarray(train_pos[:-1], jnp.float32), norm))
            selection = StepSelection(wd, int(train_idx[-1]), start)

            def consider(st):  # v drawn by the readout of the objective's demos
                if selection.seen(int(st.step)):
                    return
                tr = fit_esn_readout(step_cfg, graphdef, {**params, "trainable": st.trainable}, fit_win.inputs,
                                     fit_win.targets)
                r, _ = evaluate(policy, {**params, "trainable": tr}, train_pos[-1:], data.dt, noise_scales=(),
                                latency_repeats=1, seed=cfg.seed)
                selection.consider(int(st.step), r["frechet_mean"], st, norm)
            consider(state)
        counts = wd / "clipped_steps.json"  # per-step clip flags up to the last checkpoint (resume-safe)
        clipped = read_json(counts)["clipped"][:start] if start and counts.is_file() else []
        bar = tqdm(range(start, cfg.optimiser.steps), initial=start, total=cfg.optimiser.steps, disable=not progress,
                   desc=f"{cfg.model} {cfg.shape} seed {cfg.seed}", dynamic_ncols=True)
        for i in bar:
            state, m = step_fn(state, params["fixed"], fit_win.inputs, fit_win.targets)
            clipped.append(m["clipped"])  # a device scalar: read back only at checkpoints
            tb.add(i + 1, m)
            if (i + 1) % 50 == 0:
                bar.set_postfix(loss=f"{float(m['loss']):.2e}")
            if (i + 1) % cfg.checkpoint_every == 0 or i + 1 == cfg.optimiser.steps:  # counts first: a kill between
                clipped = [int(c) for c in clipped]                          # the two resumes from the older
                write_json(counts, {"step": i + 1, "clipped": clipped})    # checkpoint and cuts the list there
                if selection is not None:
                    consider(state)
                state = project(state)
                store.save(i + 1, checkpoint_tree(state, norm))
                tb.flush()
        if store.latest_step() is None:  # steps == 0: still leave a loadable checkpoint
            store.save(0, checkpoint_tree(state, norm))
        clipped_steps = sum(int(c) for c in clipped)
        if selection is not None:  # the best candidate's f_θ, its linear path refitted on every training demo
            state = project(selection.best(state, norm))
            selection.keep(state, norm)
    store.close()
    train_s = time.perf_counter() - t0
    params = {**params, "trainable": state.trainable}
    result, pred = evaluate_as_configured(policy, params, scored_pos, data.dt, cfg.evaluation, cfg.seed)
    tb.write(int(state.step), {"frechet_mean": result["frechet_mean"]}, prefix="eval")
    tb.close()
    metrics = {"model": cfg.model, "shape": data.name, "seed": cfg.seed, "protocol": cfg.protocol, "fold": cfg.fold,
               "scored_demos": list(scored_idx), **result,
               "train_seconds": train_s, "steps": int(state.step), "clipped_steps": clipped_steps}
    if cfg.model != "esn" and cfg.optimiser.steps:
        opt = cfg.optimiser
        metrics["bptt"] = {"objective": cfg.bptt.objective, "inner_loss": cfg.bptt.inner_loss, "steps": int(state.step),
                           "lr_init": opt.lr_init, "lr_peak": opt.lr_peak, "lr_end": opt.lr_end,
                           "module_lr": [list(m) for m in opt.module_lr]}
        if (wd / SELECTION_RECORD).is_file():
            metrics["bptt"]["selection"] = read_json(wd / SELECTION_RECORD)
    if cfg.protocol == "heldout":  # the same model on the demos it trained on, beside the held-out one
        on_train, _ = evaluate(policy, params, train_pos, data.dt, noise_scales=(), latency_repeats=1, seed=cfg.seed)
        metrics["heldout_frechet_per_fold"] = [result["frechet_mean"]]
        metrics["training_demos_frechet_mean"] = on_train["frechet_mean"]
    if (wd / "ridge.json").is_file():
        metrics["ridge"] = read_json(wd / "ridge.json")["ridge"]
    if (wd / "warm_start.json").is_file():
        ws = read_json(wd / "warm_start.json")
        metrics["warm_start_frechet"] = ws["frechet_mean"]
        metrics["warm_start_ridge"] = ws.get("ridge", cfg.readout.ridge)
        if "heldout_frechet_mean" in ws:
            metrics["warm_start_heldout_frechet"] = ws["heldout_frechet_mean"]
    write_json(wd / "metrics.json", metrics)
    write_npz(wd / "rollouts.npz", pred=pred, demo=scored_pos)
    return {"metrics": metrics, "pred": pred, "demo": scored_pos}
