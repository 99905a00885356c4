"""Train a policy for the simulated Panda: kinematic (LASA data only) or end to end through MJX.

    python -m train.sim --shape S --mode {kinematic,end_to_end} --batch N --noise SIGMA --seed N
        --workdir DIR [--steps N] [--init-run DIR] [--model esl] [--model-xml PATH] [--gpu]

``kinematic`` trains on the LASA windows with the ESL engineer's recipe
(:func:`esl_mjx.learn.pipeline.train_and_evaluate`, Alg. 1), then deploys on the arm.
``end_to_end`` fine-tunes ``--init-run`` (or trains from scratch) through the closed loop
on the arm: the loss of :mod:`esl_mjx.sim.training`, BPTT through MJX + IK + reservoir,
AdamW + clip 1.0, the batch of arms sharded over every device (:mod:`esl_mjx.sim.data_parallel`).
Either way ``DIR`` is a run directory that :func:`esl_mjx.learn.checkpoint.load_policy` reads
(``config.json`` + orbax ``checkpoints/``), plus ``sim_config.json``, ``sim_metrics.json``
(scores on the arm) and TensorBoard scalars under ``tb/``. Rerunning resumes.
``--seed 0,1,2`` with ``{seed}`` in ``--workdir``/``--init-run`` trains several seeds in
one process (one compile). User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import EslMjxError, InvalidConfigError, WorkdirError
from train.sim_configs import MODES, SimConfig, build_writer, default_config, gpu_config

__all__ = ["train_and_evaluate", "main"]

_SETUPS: dict = {}  # structure key -> SimSetup: seeds of one architecture share one compile


def _prepare(config: SimConfig, wd: pathlib.Path) -> None:
    from esl_mjx.run.atomic_write import write_json

    path = wd / "sim_config.json"
    if path.is_file():
        old = json.loads(path.read_text())
        defaults = SimConfig()  # a key an older sim_config.json lacks had the field's default
        for k in ("model", "shape", "seed", "mode", "batch", "points", "segments"):
            if old.get(k, getattr(defaults, k)) != getattr(config, k):
                raise WorkdirError(f"{str(wd)!r} holds a sim run with {k}={old.get(k)!r}, not {getattr(config, k)!r}")
    write_json(path, config.to_dict())


def _run_config(config: SimConfig):
    from train.configs import get_config

    cfg = get_config(config.model, config.shape, config.seed)
    over = {k: v for k, v in (("steps", config.lasa_steps), ("n_nodes", config.n_nodes)) if v is not None}
    return dataclasses.replace(cfg, **over)


def _end_to_end(config: SimConfig, wd: pathlib.Path, writer, progress: bool) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from tensorboardX import SummaryWriter
    from tqdm import tqdm

    from esl_mjx.data import lasa
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.learn.checkpoint import BEST_SUBDIR, CheckpointStore, checkpoint_tree, load_policy, prepare_workdir
    from esl_mjx.sim.data_parallel import check_batch, make_mesh, replicate, shard_batch
    from esl_mjx.models.policy import init_policy
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.training import SimSetup, TrainingState, batch_loss, init_training_state, make_batch, train_step
    from esl_mjx.learn.training import TrainState, make_optimizer, train_only
    from esl_mjx.data.windows import fit_normaliser

    mesh = make_mesh()
    check_batch(config.batch, mesh)  # before any compute
    data = lasa.load(config.shape)
    if config.init_run:
        policy, params, rcfg = load_policy(config.init_run, expect_model=config.model)
        if lasa.resolve_name(rcfg.shape) != data.name:
            raise InvalidConfigError(f"--init-run {config.init_run!r} was trained on {rcfg.shape!r}, not {data.name!r}")
    else:
        rcfg = _run_config(config)
        policy, params, _ = init_policy(rcfg, fit_normaliser(data.pos))
    prepare_workdir(wd, rcfg)
    tx = train_only(make_optimizer(dataclasses.replace(
        rcfg, lr_init=config.lr_peak * 1e-2, lr_peak=config.lr_peak, lr_end=config.lr_floor,
        warmup_steps=config.warmup_steps, decay_steps=max(config.steps - config.warmup_steps, 1),
        weight_decay=config.weight_decay, clip_norm=config.clip_norm)), params["trainable"], config.train_modules)
    queries = sim_queries(config.points, policy.stride)
    skey = (rcfg.model, rcfg.n_nodes, rcfg.hidden, rcfg.ens_period, id(writer), queries, config.remat,
            config.lr_peak, config.steps, config.warmup_steps, config.lr_floor, config.weight_decay, config.clip_norm,
            config.train_modules)
    setup = _SETUPS.setdefault(skey, SimSetup(policy, writer, tx, queries, config.remat))
    state = init_training_state(params["trainable"], tx, config.seed)
    store = CheckpointStore(wd)
    template = checkpoint_tree(TrainState(state.step, state.trainable, state.opt_state, state.key), params["norm"])
    _, saved = store.restore_newest_valid(template)  # a damaged newest one: reported, set aside, fall back
    if saved is not None:
        s, params = saved["state"], {**params, "norm": saved["norm"]}
        state = TrainingState(step=s.step, trainable=s.trainable, opt_state=s.opt_state, key=s.key)
    shared = replicate({"fixed": params["fixed"], "norm": params["norm"]}, mesh)
    wparams = replicate(writer.params(qpos_noise=config.noise, ctrl_noise=config.ctrl_noise), mesh)
    state = replicate(state, mesh)
    step_fn = jax.jit(train_step, static_argnames="setup", donate_argnums=0)
    stride = policy.stride if config.segments else None
    if config.select_batch:  # one fixed batch (its key is the seed's, not the step's) scores every candidate
        val_key = jax.random.fold_in(jax.random.key(config.seed), 99)
        val_batch = shard_batch(make_batch(data.pos, config.select_batch, config.points, val_key, stride), mesh)
        val_fn = jax.jit(batch_loss, static_argnames="setup")
    tb = SummaryWriter(str(wd / "tb"))
    start, arm_steps = int(state.step), config.batch * queries * policy.stride
    bar = tqdm(range(start, config.steps), initial=start, total=config.steps, disable=not progress,
               desc=f"e2e {rcfg.model} {data.name} seed {config.seed}", dynamic_ncols=True)
    t0, history, per_step_diverged, per_step_clipped = time.perf_counter(), [], [], []
    hist_path = wd / "train_history.json"  # the steps before ``start`` ran in an earlier process
    if start and hist_path.is_file():
        # Per-step lists, cut at the checkpoint resumed from: after a fallback to an older
        # checkpoint the steps past it are redone, so nothing may be counted twice.
        old = json.loads(hist_path.read_text())
        history, per_step_diverged = old["loss"][:start], old["diverged_arms"][:start]
        per_step_clipped = old.get("clipped", [])[:start]
    diverged, clipped = sum(per_step_diverged), sum(per_step_clipped)
    # Selection: the loss of step i is that of the parameters *before* its update (a fresh batch of
    # noise every step), so the parameters of the best score seen (loss + diverged_penalty x the
    # fraction of diverged arms) are kept in best_checkpoint/,
    # which load_policy (hence eval.sim) prefers; step 0 is the kinematic policy itself. With
    # select_batch, only every select_every-th step is a candidate, scored on the fixed validation batch.
    # The best parameters are written only together with a training checkpoint (and kept on the device
    # in between), the history JSON before the checkpoint, and two best steps are kept: a kill at any
    # point then resumes to the same selection as an uninterrupted run.
    best_store = CheckpointStore(wd, max_to_keep=2, subdir=BEST_SUBDIR) if config.select_best else None
    best_params, best_unsaved = None, False
    best = json.loads(hist_path.read_text()).get("best") if start and hist_path.is_file() else None
    if best_store is not None:  # a best saved after the resumed-from checkpoint is redone, not kept
        for s in list(best_store.manager.all_steps()):
            if best is None or s != best["step"]:
                best_store.manager.delete(s)

    def save_all(step: int) -> None:  # best parameters, then the history, then the training checkpoint
        nonlocal best_unsaved
        if best_unsaved:
            best_store.save(best["step"], checkpoint_tree(TrainState(jnp.asarray(best["step"], jnp.int32), best_params,
                                                                     state.opt_state, state.key), params["norm"]))
            best_unsaved = False
        write_json(hist_path, {"step": step, "loss": history, "diverged_arms": per_step_diverged,
                               "clipped": per_step_clipped, "best": best})
        store.save(step, checkpoint_tree(TrainState(state.step, state.trainable, state.opt_state, state.key),
                                         params["norm"]))

    t_loop = time.perf_counter()  # reset after the first step (below)
    step_seconds = []
    for i in bar:
        if i == start + 1:
            t_loop = time.perf_counter()  # the budget counts from after the first (compiling) step
        over_budget = config.time_budget and i > start + 1 and time.perf_counter() - t_loop > config.time_budget
        if over_budget or (config.deadline and i > start and time.time() > config.deadline):
            print(f"time budget/deadline reached after {i} steps: stopping (resumable)", flush=True)
            if store.latest_step() != i:  # step i may have just been checkpointed on schedule
                save_all(i)
            break
        key = jax.random.fold_in(jax.random.wrap_key_data(np.asarray(state.key)), i)
        batch = shard_batch(make_batch(data.pos, config.batch, config.points, key, stride), mesh)
        # The parameters before this step's update are a selection candidate (every step, or every
        # select_every-th on the validation batch); copied, since the step donates the state.
        is_candidate = best_store is not None and (not config.select_batch or i % config.select_every == 0)
        before = jax.tree.map(jnp.copy, state.trainable) if is_candidate else None
        scored = None  # metrics that score the candidate
        if is_candidate and config.select_batch:
            _, vm = val_fn(state.trainable, shared, wparams, val_batch, setup=setup)
            scored = vm = {k: float(v) for k, v in vm.items()}
            tb.add_scalar("select/loss", vm["loss"], i)
            if not progress:
                print(f"select at step {i}: validation loss {vm['loss']:.4e}, {int(vm['diverged_arms'])} diverged, "
                      f"{int(vm['unreachable_arms'])} off board", flush=True)
        ts = time.perf_counter()
        state, m = step_fn(state, shared, wparams, batch, setup=setup)
        m = {k: float(v) for k, v in m.items()}  # waits for the step
        step_s = time.perf_counter() - ts  # the first one includes compilation
        if is_candidate and not config.select_batch:
            scored = m
        if scored is not None and scored["valid_arms"] > 0:
            arms = scored["valid_arms"] + scored["diverged_arms"]
            score = scored["loss"] + config.diverged_penalty * scored["diverged_arms"] / arms
            if best is None or score < best.get("score", best["loss"]):
                best, best_params, best_unsaved = {"step": i, "loss": scored["loss"], "score": score}, before, True
        step_seconds.append(step_s)
        rate = arm_steps / step_s
        if not progress:  # a log line per step (the bar is off in batch jobs)
            print(f"step {i + 1}: loss {m['loss']:.4e}, {step_s:.2f} s, {int(m['diverged_arms'])} diverged arms, "
                  f"{int(m['unreachable_arms'])} off board (trained on)", flush=True)
        history.append(m["loss"])
        diverged += int(m["diverged_arms"])
        per_step_diverged.append(int(m["diverged_arms"]))
        m["clipped"] = float(m["grad_norm"] > config.clip_norm)  # optax clips by global norm before AdamW
        per_step_clipped.append(int(m["clipped"]))
        clipped += per_step_clipped[-1]
        bar.set_postfix(loss=f"{m['loss']:.3e}", arm_steps_s=f"{rate:.3g}", diverged=diverged)
        for k, v in {**m, "arm_steps_per_s": rate}.items():
            tb.add_scalar(f"train/{k}", v, i + 1)
        if (i + 1) % config.checkpoint_every == 0 or i + 1 == config.steps:
            save_all(i + 1)
    if store.latest_step() is None:
        store.save(0, checkpoint_tree(TrainState(state.step, state.trainable, state.opt_state, state.key),
                                      params["norm"]))
    store.close()
    tb.close()
    trainable = state.trainable
    if best_store is not None:
        if best is not None:  # the selected parameters (possibly found by an earlier process)
            trainable = best_store.restore(template)["state"].trainable
        best_store.close()
    params = {**params, "trainable": jax.device_get(trainable)}
    return dict(policy=policy, params=params, cfg=rcfg, data=data, loss_history=history,
                diverged_arms=diverged, clipped_steps=clipped, train_seconds=time.perf_counter() - t0,
                steps=int(state.step), best=best, step_seconds=step_seconds, peak_memory_gb=_peak_memory_gb())


def _peak_memory_gb() -> float | None:
    """The device's peak allocation so far (GB), where the backend reports one (GPUs do, the CPU not)."""
    import jax

    stats = jax.devices()[0].memory_stats() or {}
    return stats["peak_bytes_in_use"] / 1e9 if "peak_bytes_in_use" in stats else None


def train_and_evaluate(config: SimConfig, workdir, *, writer=None, progress: bool = True) -> dict:
    """Trains (or resumes) ``config`` in ``workdir``, scores it on the arm, writes ``sim_metrics.json``.

    ``writer`` defaults to :func:`train.sim_configs.build_writer` of ``config.model_xml``.
    """
    from esl_mjx.data import lasa
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.learn.checkpoint import load_policy
    from esl_mjx.sim.data_parallel import maybe_initialize_distributed
    from esl_mjx.learn.pipeline import train_and_evaluate as train_lasa
    from eval.sim import evaluate_policy

    maybe_initialize_distributed()
    writer = writer if writer is not None else build_writer(config.model_xml)
    wd = pathlib.Path(workdir).absolute()
    wd.mkdir(parents=True, exist_ok=True)
    _prepare(config, wd)
    if config.mode == "kinematic":
        t0 = time.perf_counter()
        lasa_metrics = train_lasa(_run_config(config), wd, progress=progress)
        policy, params, rcfg = load_policy(wd)
        out = dict(policy=policy, params=params, cfg=rcfg, data=lasa.load(config.shape), loss_history=[],
                   diverged_arms=0, train_seconds=time.perf_counter() - t0, steps=lasa_metrics["steps"],
                   lasa_frechet=lasa_metrics.get("frechet_mean"))
    else:
        out = _end_to_end(config, wd, writer, progress)
    data = out["data"]
    scores = evaluate_policy(out["policy"], out["params"], out["cfg"], writer, data.pos, data.dt,
                             config.eval_noise, config.eval_repeats, config.eval_len, config.seed)
    metrics = dict(model=config.model, mode=config.mode, shape=data.name, seed=config.seed, batch=config.batch,
                   noise=config.noise, points=config.points, steps=out["steps"],
                   train_seconds=out["train_seconds"], loss_history=out["loss_history"],
                   diverged_arms=out["diverged_arms"], clipped_steps=out.get("clipped_steps", 0), eval=scores,
                   selected=out.get("best"), step_seconds=out.get("step_seconds"),
                   peak_memory_gb=out.get("peak_memory_gb"),
                   **({"lasa_frechet": out["lasa_frechet"]} if "lasa_frechet" in out else {}))
    write_json(wd / "sim_metrics.json", metrics)
    return metrics


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise InvalidConfigError(f"--seed must be an integer or a comma-separated list, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise InvalidConfigError(f"--seed needs non-negative integers, got {text!r}")
    return seeds


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.sim", description=__doc__.splitlines()[0])
    p.add_argument("--shape", required=True)
    p.add_argument("--mode", required=True, choices=MODES)
    p.add_argument("--model", default="esl")
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--noise", type=float, default=None)
    p.add_argument("--seed", default="0")
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="end-to-end steps (kinematic: LASA steps)")
    p.add_argument("--points", type=int, default=None, help="pen points per drawing (1000: whole demo)")
    p.add_argument("--segments", action="store_true",
                   help="end-to-end: random --points-long segments of the demos (reservoir burned in on the demo)")
    p.add_argument("--init-run", default=None)
    p.add_argument("--lr-peak", type=float, default=None, help="end-to-end peak learning rate")
    p.add_argument("--train", default=None, metavar="MODULES",
                   help="end-to-end: comma-separated top-level modules to fine-tune (embed = f_θ, readout = g_θ); "
                        "default all")
    p.add_argument("--select-batch", type=int, default=None, metavar="N",
                   help="end-to-end: choose the kept parameters on one fixed batch of N arms (every 5 steps)")
    p.add_argument("--time-budget", type=float, default=None,
                   help="end-to-end: stop (checkpointed, resumable) after this many seconds of steps")
    p.add_argument("--deadline", type=float, default=None,
                   help="end-to-end: stop (checkpointed, resumable) once the clock passes this Unix time")
    p.add_argument("--model-xml", default=None)
    p.add_argument("--gpu", action="store_true", help="start from gpu_config() instead of the CPU default")
    p.add_argument("--no-remat", action="store_true")
    p.add_argument("--no-arm-eval", action="store_true", help="skip the scores on the arm (eval.sim does them)")
    p.add_argument("--compilation-cache", default=None, help="persistent XLA cache directory")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        from esl_mjx.data.lasa import resolve_name

        if args.compilation_cache:
            import jax

            jax.config.update("jax_compilation_cache_dir", args.compilation_cache)
        seeds = _seeds(args.seed)
        if len(seeds) > 1 and ("{seed}" not in args.workdir or (args.init_run and "{seed}" not in args.init_run)):
            raise InvalidConfigError("several --seed values need '{seed}' in --workdir (and --init-run)")
        base = (gpu_config if args.gpu else default_config)(model=args.model, shape=resolve_name(args.shape),
                                                            mode=args.mode, model_xml=args.model_xml)
        over = {k: v for k, v in dict(batch=args.batch, noise=args.noise, points=args.points, lr_peak=args.lr_peak,
                                      time_budget=args.time_budget, deadline=args.deadline,
                                      select_batch=args.select_batch).items() if v is not None}
        if args.train is not None:
            over["train_modules"] = tuple(m.strip() for m in args.train.split(",") if m.strip())
        if args.steps is not None:
            over["steps" if args.mode == "end_to_end" else "lasa_steps"] = args.steps
        if args.no_arm_eval:
            over["eval_noise"] = ()
        base = dataclasses.replace(base, remat=not args.no_remat, segments=args.segments, **over)
        from esl_mjx.run.cli import writable_dir
        from eval.sim import format_level

        for seed in seeds:  # every output folder, before the writer compiles
            writable_dir(args.workdir.format(seed=seed), "--workdir")
        writer = build_writer(args.model_xml)
        for seed in seeds:
            init = args.init_run.format(seed=seed) if args.init_run else None
            cfg = dataclasses.replace(base, seed=seed, init_run=init)
            m = train_and_evaluate(cfg, args.workdir.format(seed=seed), writer=writer, progress=not args.no_progress)
            fr = "  ".join(f"σ={k}: {format_level(v)}" for k, v in m["eval"].items())
            print(f"{m['model']} {m['mode']} {m['shape']} seed {seed}: arm Fréchet {fr} "
                  f"({m['steps']} steps, {m['train_seconds']:.0f} s, {m['diverged_arms']} diverged arms)")
    except EslMjxError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
