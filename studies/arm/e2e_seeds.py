"""The study's end-to-end fine-tune of every seed in one compiled program (:mod:`esl_mjx.sim.seed_stack`).

Each seed fine-tunes its own kinematic run through the arm (MJX + IK + reservoir), exactly as
``train.sim --mode end_to_end --init-run KIN`` would: the same :class:`~esl_mjx.sim.config.SimConfig`,
optimiser, batches (arm ``i`` of seed ``s`` at step ``t``: the noise key ``fold_in(state_s.key, t)``),
fixed validation batch and selection rule (:func:`esl_mjx.sim.selection.improves`, step 0
the kinematic policy itself). What changes is that the seeds are stacked on a leading axis, so one
compile and one launch per step serve them all, and that the program checkpoints the stacked state
(``workdir/e2e_program/``: a rerun resumes there). When it stops (its steps done, or ``until``, a Unix
time after which no step starts) every seed's run folder ``workdir/e2e_<seed>`` is written in train.sim's
layout: ``config.json``, its selected parameters in ``best_checkpoint/``, the last state in
``checkpoints/``, ``train_history.json`` and ``metrics.json`` (the curves: training and validation loss).
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError, WorkdirError
from esl_mjx.learn.run_dir import checkpoint_tree, load_policy
from esl_mjx.learn.training import init_train_state
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import BEST_CHECKPOINT, METRICS, read_json
from esl_mjx.sim import seed_stack as ss
from esl_mjx.sim.closed_loop import sim_queries
from esl_mjx.sim.config import SimConfig
from esl_mjx.sim.data_parallel import make_mesh
from esl_mjx.sim.pipeline import VALIDATION_STREAM, demo_split, resolve_run, run_metrics, schedule_run, sim_optimizer
from esl_mjx.sim.run_dir import HISTORY, prepare_run_dir
from esl_mjx.sim.selection import improves
from esl_mjx.sim.training import NOISE_STREAM, SimSetup, make_batch

__all__ = ["PROGRAM", "Precompiled", "precompile", "prepare_workdirs", "steps_done", "train_seeds"]

PROGRAM = "program"  # <name>_program: the stacked state's checkpoints and curves, under the workdir
_CURVES = "curves.json"
_SEEDS = "seeds.json"  # the program folder's seeds, in stacking order


def _check(configs: list[SimConfig]) -> None:
    keep = {k: v for k, v in dataclasses.asdict(configs[0]).items() if k not in ("run", "init_run")}
    for c in configs[1:]:
        other = {k: v for k, v in dataclasses.asdict(c).items() if k not in ("run", "init_run")}
        if other != keep or c.seed == configs[0].seed:
            raise InvalidConfigError(f"one program trains seeds of one setup: seed {c.seed}'s config differs "
                                     "from the first's in more than its seed and init_run")


def prepare_workdirs(configs: list[SimConfig], workdir: pathlib.Path, name: str = "e2e") -> pathlib.Path:
    """Before any compute: every seed's run folder ``workdir/<name>_<seed>`` takes (or already holds) its
    config (:func:`~esl_mjx.sim.run_dir.prepare_run_dir`: another config is a
    :class:`~esl_mjx.errors.WorkdirError`), and the program's folder records its seeds, so a stacked state
    is resumed only by the seeds, in the order, and (through their folders) the configs that made it.
    Returns the program's folder."""
    for c in configs:
        prepare_run_dir(pathlib.Path(workdir) / f"{name}_{c.seed}", c)
    wd = pathlib.Path(workdir) / f"{name}_{PROGRAM}"
    seeds = [c.seed for c in configs]
    if (wd / _SEEDS).is_file() and (old := read_json(wd / _SEEDS)["seeds"]) != seeds:
        raise WorkdirError(f"{str(wd)!r} holds the stacked state of seeds {old}, not {seeds}; use a new --runs folder")
    wd.mkdir(parents=True, exist_ok=True)
    write_json(wd / _SEEDS, dict(seeds=seeds))
    return wd


@dataclasses.dataclass
class _Program:
    """What one stacked fine-tune needs, built from its configs and the runs they start from."""

    configs: list[SimConfig]
    setup: SimSetup
    mesh: Any
    start: Any  # the stacked TrainState before step 0
    norms: Any
    shared: Any
    wparams: Any
    val: Any  # the fixed validation batch (None: select on nothing)
    train_pos: np.ndarray
    stride: int | None

    def batch(self, keys: np.ndarray, i: int):
        """Step ``i``'s stacked training batch; ``keys``: every seed's state key (its raw data)."""
        c0 = self.configs[0]
        return ss.shard_seeds(ss.stack([make_batch(self.train_pos, c0.batch, c0.points, jax.random.fold_in(
            jax.random.wrap_key_data(keys[s]), i), self.stride) for s in range(len(self.configs))]), self.mesh)


def _check_writer(configs: list[SimConfig], writer: Any) -> None:
    """The writer has the settings the configs train with (an ideal writer without physics settings, e.g.
    :class:`~esl_mjx.sim.point_writer.PointWriter`, counts as the reference's)."""
    wc = getattr(writer, "config", None)
    got = SimConfig().writer_overrides if wc is None else dict(ik_iterations=wc.ik_iterations, timestep=wc.timestep)
    if got != configs[0].writer_overrides:
        raise InvalidConfigError(f"the writer trains with {got}, the configs ask for {configs[0].writer_overrides}")


def _program(configs: list[SimConfig], writer: Any, init_runs: list[str]) -> _Program:
    c0, data = configs[0], lasa.load(configs[0].shape)
    train_pos, _ = demo_split(c0, data)
    loaded = [load_policy(r, expect_model=c.model)[:2] for c, r in zip(configs, init_runs)]
    policy = loaded[0][0]
    txs = [sim_optimizer(c, p["trainable"]) for c, (_, p) in zip(configs, loaded)]
    setup = SimSetup(policy, writer, txs[0], sim_queries(c0.points, policy.stride), c0.remat)
    mesh = make_mesh()
    start = ss.stack([init_train_state(c.run, p["trainable"], tx, NOISE_STREAM)
                      for c, (_, p), tx in zip(configs, loaded, txs)])
    norms = ss.stack([p["norm"] for _, p in loaded])
    shared = ss.replicate_seeds({"fixed": ss.stack([p["fixed"] for _, p in loaded]), "norm": norms}, mesh)
    wparams = ss.replicate_seeds(writer.params(qpos_noise=c0.noise, ctrl_noise=c0.ctrl_noise), mesh)
    stride = policy.stride if c0.segments else None
    val = None
    if c0.select_batch:
        val = ss.shard_seeds(ss.stack([make_batch(train_pos, c0.select_batch, c0.points, jax.random.fold_in(
            jax.random.key(c.seed), VALIDATION_STREAM), stride) for c in configs]), mesh)
    return _Program(configs, setup, mesh, start, norms, shared, wparams, val, train_pos, stride)


@dataclasses.dataclass
class Precompiled:
    """The stacked step and validation loss compiled ahead of a fine-tune (:func:`precompile`); ``key``:
    what they were compiled for (the configs without their starting runs, the policy's structure)."""

    key: tuple
    train_step: Any
    batch_loss: Any | None


def _key(configs: list[SimConfig], setup: SimSetup) -> tuple:
    """What a compiled step is for: the configs apart from the runs they start from, the optimiser those
    runs' recipes give (:func:`~esl_mjx.sim.pipeline.schedule_run`, its unused step count aside), and the
    policy's structure (one :class:`~esl_mjx.models.policy.Policy` object per structure), writer and queries."""
    opts = tuple(dataclasses.replace(schedule_run(c).optimiser, steps=0) for c in configs)
    own = tuple({k: v for k, v in dataclasses.asdict(c).items() if k not in ("run", "init_run")} for c in configs)
    return (repr(own), opts, setup.policy, setup.writer, setup.queries, setup.remat)


def precompile(configs: list[SimConfig], writer: Any, init_run: str | pathlib.Path) -> Precompiled:
    """Compiles :func:`train_seeds`'s step for ``configs`` before their starting runs exist, from one run of
    the same structure standing in for every seed (``init_run``: the first seed's, e.g. its kinematic fit):
    the arrays' shapes, not their values, make the program. Nothing is written. A study runs it in a thread
    beside its other fits, so the fine-tune's compile is off the critical path."""
    _check(configs)
    _check_writer(configs, writer)
    recipe = resolve_run(dataclasses.replace(configs[0], init_run=str(init_run))).run  # its seed: configs[0]'s
    configs = [dataclasses.replace(c, run=dataclasses.replace(recipe, seed=c.seed)) for c in configs]
    pr = _program(configs, writer, [str(init_run)] * len(configs))
    state = ss.replicate_seeds(pr.start, pr.mesh)
    progs = ss.SeedPrograms()
    step = progs.train_step.lower(state, pr.shared, pr.wparams, pr.batch(np.asarray(pr.start.key), 0),
                                  setup=pr.setup).compile()
    loss = None if pr.val is None else progs.batch_loss.lower(state.trainable, pr.shared, pr.wparams, pr.val,
                                                              setup=pr.setup).compile()
    return Precompiled(_key(configs, pr.setup), step, loss)


def steps_done(workdir: pathlib.Path, name: str = "e2e") -> int:
    """The steps the program ``workdir/<name>_program`` has saved (0 where it has none): a rerun that finds
    them all has nothing to compile."""
    path = pathlib.Path(workdir) / f"{name}_{PROGRAM}" / _CURVES
    return len(read_json(path)["loss"]) if path.is_file() else 0


def train_seeds(configs: list[SimConfig], workdir: pathlib.Path, writer: Any, until: float | None = None,
                log=print, name: str = "e2e", precompiled: Precompiled | None = None) -> list[pathlib.Path]:
    """Fine-tunes ``configs`` (end_to_end, one per seed, ``init_run`` each) in one program; their run folders
    ``workdir/<name>_<seed>``, the program's own state in ``workdir/<name>_program``. ``precompiled``
    (:func:`precompile` for the same configs) is used where it takes the inputs; else the step compiles."""
    _check(configs)
    _check_writer(configs, writer)
    configs = [resolve_run(c) for c in configs]
    wd = prepare_workdirs(configs, workdir, name)
    c0 = configs[0]
    pr = _program(configs, writer, [c.init_run for c in configs])
    store = CheckpointStore(wd)
    start = pr.start
    _, saved = store.restore_newest_valid({"state": start, "best": start.trainable})
    curves = read_json(wd / _CURVES) if saved is not None else dict(loss=[], diverged=[], clipped=[], val=[], best=[None] * len(configs))
    state, best_params = (saved["state"], saved["best"]) if saved else (start, jax.tree.map(jnp.copy, start.trainable))
    first = int(np.asarray(state.step)[0])
    curves = {k: v[:first] if k in ("loss", "diverged", "clipped") else v for k, v in curves.items()}
    curves["val"] = [v for v in curves["val"] if v["step"] < first]
    state = ss.replicate_seeds(state, pr.mesh)
    programs = ss.SeedPrograms()
    setup, shared, wparams = pr.setup, pr.shared, pr.wparams
    pre = precompiled if precompiled is not None and precompiled.key == _key(configs, setup) else None
    if precompiled is not None and pre is None:
        log("end to end: the precompiled step is for another setup; compiling it")

    def run(which: str, *args):  # ``which`` of the precompiled programs where they take these inputs, else jit's
        nonlocal pre
        if pre is not None and getattr(pre, which) is not None:
            try:
                return getattr(pre, which)(*args)
            except (TypeError, ValueError) as e:  # raised before any buffer is donated
                log(f"end to end: the precompiled {which} does not take these inputs ({str(e).splitlines()[0]}); "
                    "compiling it")
                pre = None
        return getattr(programs, which)(*args, setup=setup)

    def save(step: int) -> None:
        store.save(step, {"state": state, "best": best_params})
        write_json(wd / _CURVES, curves)

    t0 = time.perf_counter()
    for i in range(first, c0.steps):
        if until is not None and i > first and time.time() > until:
            log(f"end to end: no step after the deadline; stopping at step {i} of {c0.steps}")
            break
        batch = pr.batch(np.asarray(state.key), i)
        if pr.val is not None and i % c0.select_every == 0:  # the parameters before step i's update compete
            _, vm = run("batch_loss", state.trainable, shared, wparams, pr.val)
            vm = {k: np.asarray(v, float) for k, v in vm.items()}
            new = [improves(i, {k: float(v[s]) for k, v in vm.items()}, b, c0.diverged_penalty)
                   for s, b in enumerate(curves["best"])]  # each seed by the rule of a run of its own
            if any(n is not None for n in new):
                mask = jnp.asarray([n is not None for n in new])
                best_params = jax.tree.map(lambda new, old: jnp.where(mask.reshape((-1,) + (1,) * (new.ndim - 1)),
                                                                      new, old), state.trainable, best_params)
                curves["best"] = [b if n is None else n for n, b in zip(new, curves["best"])]
            curves["val"].append(dict(step=i, loss=vm["loss"].tolist(), diverged=vm["diverged_arms"].tolist()))
        ts = time.perf_counter()
        state, m = run("train_step", state, shared, wparams, batch)
        m = {k: np.asarray(v, float).tolist() for k, v in m.items()}
        curves["loss"].append(m["loss"])
        curves["diverged"].append([int(x) for x in m["diverged_arms"]])
        curves["clipped"].append([int(g > c0.clip_norm) for g in m["grad_norm"]])
        log(f"end to end step {i}: loss {' '.join(f'{x:.4f}' for x in m['loss'])} "
            f"({time.perf_counter() - ts:.2f} s)")
        if (i + 1) % c0.checkpoint_every == 0:
            save(i + 1)
    steps = int(np.asarray(state.step)[0])
    save(steps)
    store.close()
    seconds = time.perf_counter() - t0
    return [_write_seed(c, pathlib.Path(workdir) / f"{name}_{c.seed}", s, state, best_params, pr.norms, curves, steps,
                        seconds) for s, c in enumerate(configs)]


def _write_seed(config: SimConfig, run: pathlib.Path, s: int, state, best_params, norms, curves, steps: int,
                seconds: float) -> pathlib.Path:
    """Seed ``s``'s run folder in train.sim's layout (its end-to-end policy is what load_policy reads)."""
    wd = prepare_run_dir(run, config)
    own, norm = jax.device_get(ss.unstack(state, s)), jax.device_get(ss.unstack(norms, s))
    store = CheckpointStore(wd)
    store.save(steps, checkpoint_tree(own, norm))
    store.close()
    best = curves["best"][s]
    if config.select_best and best is not None:
        kept = own._replace(step=jnp.asarray(best["step"], jnp.int32),
                            trainable=jax.device_get(ss.unstack(best_params, s)))
        store = CheckpointStore(wd, max_to_keep=1, subdir=BEST_CHECKPOINT)
        store.save(best["step"], checkpoint_tree(kept, norm))
        store.close()
    loss, diverged, clipped = ([row[s] for row in curves[k]] for k in ("loss", "diverged", "clipped"))
    val = [dict(step=v["step"], loss=v["loss"][s], diverged=v["diverged"][s]) for v in curves["val"]]
    write_json(wd / HISTORY, dict(step=steps, loss=loss, diverged_arms=diverged, clipped=clipped, best=best))
    out = dict(data=lasa.load(config.shape), steps=steps, train_seconds=seconds, loss_history=loss,
               diverged_arms=sum(diverged), clipped_steps=sum(clipped), best=best)
    write_json(wd / METRICS, run_metrics(config, out, scores={}) | dict(validation=val,
                                                                      program=dict(seeds=len(curves["best"]))))
    return wd
