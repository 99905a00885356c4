"""Train and evaluate one multi-task model (paper, Table 2) on a list of LASA shapes.

    python -m train.lasa_multi --model {esl,esn,ff,ff_ens} --shapes {paper,all,S,C,...} \\
        --seed N --workdir DIR [--steps N] [--no-heldout]

Writes (atomically) ``DIR/config.json``, ``DIR/metrics.json`` and ``DIR/rollouts.npz``
(``pred_<shape>`` (7, 1009, 2), ``demo_<shape>`` (7, 1000, 2), ``heldout_pred_<shape>``
(1009, 2)); training resumes from the newest orbax checkpoint under ``DIR/ckpt*``.
Configs are code: :func:`default_config`; the CLI only picks model, shapes, seed, steps.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.run import atomic_write
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import checkpoint as ckpt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig, resolve_shapes
from esl_mjx.multitask.evaluation import drawing_latency_ms, evaluate_drawings, make_params
from esl_mjx.learn.config import MODELS
from esl_mjx.run.cli import run_cli, writable_dir

__all__ = ["default_config", "train_model", "train_and_evaluate", "main"]


# Beyond the paper, as in the single-task runs (docs/results.md, docs/results_multitask.md): stride-48
# windows, 21 per demo, input noise 0.02 from window 1 (all models); the ESL's g_θ gets a linear path
# warm-started by ridge regression (λ = WARM_RIDGE, conditioner output zero at init) before BPTT.
TRAINING_DATA = dict(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1)
# Measured on the paper list, seed 0 (docs/results_multitask.md): with the conditioner's output zeroed the
# warm start is task-blind (Fréchet 25.2); with its random init kept (zero_conditioner=False) the states carry
# random image features and the warm start draws 2.78. Every BPTT fine-tune tried diverged (peak 1e-3: loss
# 4e-3 -> 3e2 in 3 steps; peak 1e-6, 20 steps: 2.78 -> 115; zero conditioner, 50 steps: 25 -> 18,089), so the
# ESL's default is the warm start with 0 BPTT steps (pass --steps N, and lr via overrides, to fine-tune).
ESL_WARM = dict(readout="linear+mlp", warm_start=True, zero_conditioner=False, ridge=1e-3, steps=0,
                overrides=(("lr_peak", 1e-6),))


def default_config(model: str = "esl", shapes: str = "paper", seed: int = 0, **kw) -> MultiTaskConfig:
    """The multi-task run of the paper's App. C (full batch: all 7 demos of every shape per step),
    with the training-data changes and (ESL) the warm-started readout above."""
    base = dict(TRAINING_DATA, **(ESL_WARM if model == "esl" else {}))
    return MultiTaskConfig(model=model, shapes=resolve_shapes(shapes), seed=seed, demos_per_step=7, **(base | kw))


def train_model(cfg: MultiTaskConfig, data: mtt.MultiTaskData, ckpt_dir: pathlib.Path, log=print):
    """(graphdef, trainable, fixed) after training (or the ESN ridge fit), resuming from ``ckpt_dir``."""
    graphdef, trainable, fixed = mt.init_multitask(cfg)
    if cfg.model == "esn":
        model = mtt.fit_esn(nnx.merge(graphdef, trainable, fixed), data, cfg.ridge, cfg.input_noise,
                            cfg.noise_from_window, seed=cfg.seed)
        return (*nnx.split(model, nnx.Param, ...),)
    state = mtt.init_train_state(cfg.run_config(), trainable)
    start, saved = ckpt.restore_latest(ckpt_dir, state, log)
    if start is not None:
        state = saved
        log(f"resumed from step {start}")
    elif cfg.warm_start:  # ridge fit of g_θ's linear path (f_θ = 0 at init), then BPTT fine-tunes everything
        t = time.time()
        model = mtt.warm_start_esl(nnx.merge(graphdef, trainable, fixed), data, cfg.ridge, cfg.input_noise,
                                   cfg.noise_from_window, seed=cfg.seed)
        state = mtt.init_train_state(cfg.run_config(), nnx.split(model, nnx.Param, ...)[1])
        ckpt.save(ckpt_dir, 0, state)
        log(f"warm start: ridge fit in {time.time() - t:.0f} s")
    step_fn = jax.jit(mtt.make_train_step(graphdef, cfg, cfg.demos_per_step))
    loss, t0 = jnp.nan, time.time()
    for i in range(int(state.step), cfg.steps):
        state, loss = step_fn(state, fixed, data.inputs, data.targets, data.images)
        if (i + 1) % cfg.checkpoint_every == 0 or i + 1 == cfg.steps:
            ckpt.save(ckpt_dir, i + 1, state)
        if i % 100 == 0 or i + 1 == cfg.steps:
            log(f"step {i + 1}/{cfg.steps} loss {float(loss):.5f} ({time.time() - t0:.0f} s)")
    return graphdef, state.trainable, fixed


def _per_shape(shapes, values) -> dict[str, float]:
    return {s: float(np.mean(v)) for s, v in zip(shapes, values)}


def train_and_evaluate(cfg: MultiTaskConfig, workdir: str | pathlib.Path, log=print) -> dict:
    """Trains (resumably), draws every demo of every shape closed-loop, writes metrics and rollouts."""
    workdir = pathlib.Path(workdir)
    ckpt.check_workdir(cfg, workdir)  # refuses another architecture's folder before any compute
    t0 = time.time()
    data = mtt.prepare_data(cfg)
    graphdef, trainable, fixed = train_model(cfg, data, workdir / "ckpt", log)
    train_s = time.time() - t0
    policy = mt.make_multitask_policy(cfg, graphdef)
    params = make_params(cfg.model, graphdef, trainable, fixed, data.norm, data.images)
    ev = evaluate_drawings(policy, params, data.demos, cfg.shapes, cfg.noise_scales, cfg.noise_repeats, cfg.seed)
    lat = drawing_latency_ms(policy, cfg.model, graphdef, trainable, fixed, data.norm, data.images[:1],
                             jnp.asarray(data.demos[0, 0, 0]), cfg.latency_repeats)
    arrays = {f"pred_{s}": ev["pred"][i] for i, s in enumerate(cfg.shapes)}
    arrays.update({f"demo_{s}": data.demos[i] for i, s in enumerate(cfg.shapes)})
    held = None
    if cfg.heldout:  # leave-one-demo-out: train on demos 0-5, draw demo 6 from its start
        hdata = mtt.prepare_data(cfg, heldout=True)
        hg, ht, hf = train_model(cfg, hdata, workdir / "ckpt_heldout", log)
        hparams = make_params(cfg.model, hg, ht, hf, hdata.norm, hdata.images)
        held = evaluate_drawings(mt.make_multitask_policy(cfg, hg), hparams, data.demos[:, 6:7], cfg.shapes)
        arrays.update({f"heldout_pred_{s}": held["pred"][i, 0] for i, s in enumerate(cfg.shapes)})
    metrics = {
        "model": cfg.model, "shapes": list(cfg.shapes), "seed": cfg.seed, "steps": cfg.steps,
        "frechet_mean": float(ev["frechet"].mean()), "frechet_per_demo": ev["frechet"].tolist(),
        "per_shape": _per_shape(cfg.shapes, ev["frechet"]),
        "jerk_mean": float(ev["jerk"].mean()), "dtw_velocity_mean": float(ev["dtw_velocity"].mean()),
        "latency_ms": lat["median_ms"], "latency": lat, "device": jax.devices()[0].device_kind,
        "noise_sweep": ev["noise_sweep"],
        "heldout_frechet_mean": None if held is None else float(held["frechet"].mean()),
        "heldout_per_shape": None if held is None else _per_shape(cfg.shapes, held["frechet"]),
        "train_seconds": train_s, "total_seconds": time.time() - t0,
    }
    atomic_write.write_npz(workdir / "rollouts.npz", **arrays)
    atomic_write.write_json(workdir / "metrics.json", metrics)
    log(f"{cfg.model} on {len(cfg.shapes)} shapes: Fréchet {metrics['frechet_mean']:.3f}, held-out "
        f"{metrics['heldout_frechet_mean']}, latency {lat['median_ms']:.2f} ms")
    return metrics


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m train.lasa_multi", description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--shapes", default="paper", help="'paper' (10 letters), 'all' (30) or names, comma-separated")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="training steps (default: the paper's 2010)")
    p.add_argument("--no-heldout", action="store_true", help="skip the leave-one-demo-out model")
    a = p.parse_args(argv)
    extra = {} if a.steps is None else {"steps": a.steps}
    cfg = default_config(a.model, a.shapes, a.seed, heldout=not a.no_heldout, **extra)  # validates first
    train_and_evaluate(cfg, writable_dir(a.workdir, "--workdir"))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
