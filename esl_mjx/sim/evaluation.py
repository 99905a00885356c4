"""Policies deployed on the simulated Panda under joint noise, scored against their demos (``eval.sim``).

Every demo is drawn ``repeats`` times per noise level in the closed loop through the arm
(:mod:`esl_mjx.sim.closed_loop`) and the pen trace is scored against its demo with
:mod:`esl_mjx.data.metrics` (Fréchet; mean squared jerk and velocity DTW at the dataset's dt).
Arm ``i`` of every run meets the same noise keys and start, so runs pair arm for arm
(:mod:`esl_mjx.sim.paired`). Run directories (``train.lasa`` or ``train.sim``) are labelled by
model and mode; runs of one label (seeds) are pooled.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from esl_mjx.errors import InvalidConfigError, RunFileError
from esl_mjx.run.run_dir import read_json
from esl_mjx.sim.programs import SimPrograms
from esl_mjx.sim.run_dir import sim_fields

__all__ = ["run_label", "evaluate_policy", "evaluate_policies", "format_level", "evaluate_runs", "merge_results",
           "plot_robustness", "write_evaluation", "EVAL_FILE", "PLOT_FILE"]

EVAL_FILE, PLOT_FILE = "sim_eval.json", "sim_robustness.png"
_NAMES = {"esl": "ESL", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ens"}


def run_label(run_dir: str | os.PathLike) -> tuple[str, str]:
    """``(label, mode)`` of a run directory: its model, and for a sim run its mode (a LASA run is kinematic)."""
    from esl_mjx.learn.run_dir import read_policy_config

    cfg = read_policy_config(run_dir)
    sim = sim_fields(run_dir)
    mode = sim.get("mode", "kinematic")
    name = _NAMES[cfg.model]
    if mode == "end_to_end":  # fine-tunes at different learning rates are different models
        mods = "+".join(sim.get("train_modules") or ())
        what = ", ".join(x for x in (mods, f"lr {sim['lr_peak']:g}" if "lr_peak" in sim else "") if x)
        name += f" (end to end, {what})" if what else " (end to end)"
    elif cfg.model == "esl":
        name += " (kinematic)"
    return name, mode


def _stat(x, fn=None):
    """``fn(x)`` (default the mean) as a float, or ``None`` for an empty array (no arm to score)."""
    return float((fn or np.mean)(x)) if len(x) else None


def evaluate_policy(policy, params, cfg, programs: SimPrograms, demos, dt: float, noise, repeats: int = 1,
                    points: int = 1000, seed: int = 0, per_arm: bool = False) -> dict:
    """Scores of one policy on the arm: ``{sigma: {frechet_mean, frechet_std, jerk, dtw_velocity, ...}}``.

    demos (D, T, 2); each is drawn ``repeats`` times per sigma (``D * repeats`` arms, one batch), arm ``i``
    with key ``split(fold_in(key(seed), level), D * repeats)[i]``. Scores are over every arm with a finite
    trace, those that left the board included (that is their drawing); when none has one there is no
    score (``None``), not the Fréchet of a placeholder trace. ``frechet_on_board_mean``: the arms that
    never left the board. ``per_arm``: each level also keeps ``per_arm = {frechet, on_board, jerk}``, one entry
    per arm in arm order, diverged arms included (Fréchet and jerk ``None``, not on board), so that two
    policies scored with the same ``seed`` pair arm for arm (the arm study, ``studies/arm``, pairs them so).
    """
    import jax

    from esl_mjx.sim.closed_loop import sim_queries

    starts, refs = _arms(demos, repeats, points)
    fn, metric = programs.closed_loop(policy, cfg, sim_queries(points, policy.stride))
    out = {}
    for i, sigma in enumerate(noise):
        keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), len(refs))
        tr = fn(params, programs.writer.params(qpos_noise=float(sigma)), keys, starts)
        out[f"{float(sigma):g}"] = _level(sigma, tr, refs, metric, dt, per_arm)
    return out


def evaluate_policies(items, programs: SimPrograms, demos, dt: float, noise, repeats: int = 1, points: int = 1000,
                      per_arm: bool = False) -> list[dict]:
    """:func:`evaluate_policy` of every ``(policy, params, cfg, seed)`` of ``items``, in their order, with
    the policies of one architecture drawn together: their parameters stacked
    (:func:`esl_mjx.sim.seed_stack.stack`) through :meth:`SimPrograms.stacked_loop`, one compile and
    one launch per sigma for all of them. Each policy meets the keys, starts and arms that
    :func:`evaluate_policy` gives it, so the scores are the same up to the reservoir product's rounding
    (the gather matvec, its ELL padded to the widest of the stack).
    """
    import jax
    import jax.numpy as jnp

    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.programs import architecture
    from esl_mjx.sim.seed_stack import stack

    starts, refs = _arms(demos, repeats, points)
    groups: dict[tuple, list[int]] = {}
    for j, (_, _, cfg, _) in enumerate(items):
        groups.setdefault(architecture(cfg), []).append(j)
    out: list[dict] = [{} for _ in items]
    for members in groups.values():
        policy, _, cfg, _ = items[members[0]]
        fn = programs.stacked_loop(policy, cfg, sim_queries(points, policy.stride))
        params = stack([items[j][1] for j in members])
        for i, sigma in enumerate(noise):
            keys = jnp.stack([jax.random.split(jax.random.fold_in(jax.random.key(items[j][3]), i), len(refs))
                              for j in members])
            tr = fn(params, programs.writer.params(qpos_noise=float(sigma)), keys, starts)
            for m, j in enumerate(members):
                one = jax.tree.map(lambda x: x[m], tr)
                out[j][f"{float(sigma):g}"] = _level(sigma, one, refs, programs.scores, dt, per_arm)
    return out


def _arms(demos, repeats: int, points: int):
    """``(starts (D repeats, 2), refs (D repeats, points, 2))`` of demos (D, T, 2): arm ``i`` draws demo ``i % D``."""
    import jax.numpy as jnp

    demos = np.asarray(demos, np.float32)[:, :points]
    idx = np.tile(np.arange(len(demos)), repeats)
    return jnp.asarray(demos[idx, 0]), jnp.asarray(demos[idx])


def _level(sigma, tr, refs, metric, dt: float, per_arm: bool) -> dict:
    """One noise level's record from the arms' :class:`~esl_mjx.sim.closed_loop.SimTrace` (see evaluate_policy)."""
    import jax.numpy as jnp

    drawn, off = np.asarray(tr.drawn), np.asarray(tr.unreachable)
    pen = jnp.where(jnp.asarray(drawn)[:, None, None], tr.pen, refs[:, :1])  # diverged arms: not scored
    fr, jerk, dtwv = (np.asarray(a) for a in metric(pen, refs, float(dt)))
    on = drawn & ~off
    rec = dict(sigma=float(sigma), frechet=fr[drawn].tolist(), on_board=on[drawn].tolist(),
               frechet_mean=_stat(fr[drawn]), frechet_std=_stat(fr[drawn], np.std), jerk=_stat(jerk[drawn]),
               dtw_velocity=_stat(dtwv[drawn]), frechet_on_board_mean=_stat(fr[on]), arms=int(len(refs)),
               diverged_arms=int((~drawn).sum()), unreachable_arms=int((drawn & off).sum()))
    if per_arm:
        rec["per_arm"] = dict(frechet=[float(f) if d else None for f, d in zip(fr, drawn)], on_board=on.tolist(),
                              jerk=[float(j) if d else None for j, d in zip(jerk, drawn)])
    return rec


def format_level(v: dict) -> str:
    """One noise level's scores in a line: ``mean±std (N div., M off board)``, or ``all diverged``.

    >>> format_level(dict(frechet_mean=2.5, frechet_std=0.25, diverged_arms=0, unreachable_arms=3))
    '2.500±0.250 (3 off board)'
    """
    if v["frechet_mean"] is None:
        return "all diverged"
    notes = [f"{v[k]} {what}" for k, what in (("diverged_arms", "div."), ("unreachable_arms", "off board")) if v.get(k)]
    return f"{v['frechet_mean']:.3f}±{v['frechet_std']:.3f}" + (f" ({', '.join(notes)})" if notes else "")


def _pool(items: list) -> dict:
    """One label's entry: the runs' per-arm scores concatenated in run order, per noise level."""
    entry = {"runs": [r for r, _, _ in items], "seeds": [s for _, s, _ in items]}
    for key in items[0][2]:
        fr = np.concatenate([np.asarray(res[key]["frechet"], np.float64) for _, _, res in items])
        on = np.concatenate([np.asarray(res[key]["on_board"], bool) for _, _, res in items])
        scored = [res[key] for _, _, res in items if res[key]["frechet_mean"] is not None]
        entry[key] = dict(sigma=items[0][2][key]["sigma"], frechet=fr.tolist(), on_board=on.tolist(),
                          frechet_mean=_stat(fr), frechet_std=_stat(fr, np.std),
                          frechet_seed_means=[res[key]["frechet_mean"] for _, _, res in items],
                          jerk=_stat([r["jerk"] for r in scored]),
                          dtw_velocity=_stat([r["dtw_velocity"] for r in scored]),
                          frechet_on_board_mean=_stat(fr[on]),
                          arms=int(sum(res[key]["arms"] for _, _, res in items)),
                          diverged_arms=int(sum(res[key]["diverged_arms"] for _, _, res in items)),
                          unreachable_arms=int(sum(res[key]["unreachable_arms"] for _, _, res in items)))
    return entry


def evaluate_runs(runs, shape: str, noise, repeats: int, points: int, programs: SimPrograms, seed: int = 0) -> dict:
    """``{label: {sigma: pooled stats, "runs": [...], "seeds": [...]}}`` over the run directories."""
    from esl_mjx.data import lasa
    from esl_mjx.learn.run_dir import load_policy

    data = lasa.load(shape)
    per_label: dict = {}
    for run in runs:
        label, _ = run_label(run)
        policy, params, cfg = load_policy(run)
        if lasa.resolve_name(cfg.shape) != data.name:
            raise InvalidConfigError(f"run {str(run)!r} was trained on {cfg.shape!r}, not {data.name!r}")
        res = evaluate_policy(policy, params, cfg, programs, data.pos, data.dt, noise, repeats, points, seed)
        per_label.setdefault(label, []).append((str(run), cfg.seed, res))
    return {label: _pool(items) for label, items in per_label.items()}


def plot_robustness(results: dict, path, shape: str) -> None:
    """Fréchet (mean ± std) vs joint-noise sigma, one curve per label; PNG written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from esl_mjx.run.atomic_write import atomic_path

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    for label, entry in results.items():
        levels = [v for k, v in entry.items() if isinstance(v, dict) and v["frechet_mean"] is not None]
        ax.errorbar([v["sigma"] for v in levels], [v["frechet_mean"] for v in levels],
                    yerr=[v["frechet_std"] for v in levels], marker="o", capsize=3, label=label)
    ax.set_xlabel("joint noise σ (rad)")
    ax.set_ylabel("pen-trace Fréchet (LASA units)")
    ax.set_title(f"{shape} on the simulated Panda")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def merge_results(paths, shape: str) -> tuple[dict, list[float]]:
    """The ``results`` of several ``sim_eval.json`` of one shape, noise levels and length, combined."""
    res, ref = {}, None
    for path in paths:
        try:
            d = read_json(path)
        except RunFileError as e:  # missing, cut or not an object
            raise InvalidConfigError(f"--merge: cannot read {str(path)!r}: {e}") from None
        key = (d.get("shape"), d.get("noise"), d.get("points"))
        if d.get("shape") != shape or (ref is not None and key != ref):
            raise InvalidConfigError(f"--merge: {str(path)!r} has shape/noise/points {key}, expected {ref or shape}")
        ref = key
        res.update(d["results"])
    return res, list(ref[1])


def write_evaluation(workdir: str | os.PathLike, shape: str, noise, repeats: int, points: int, results: dict) -> None:
    """``workdir/sim_eval.json`` (shape, noise, repeats, points, results) and ``sim_robustness.png``, atomically."""
    from esl_mjx.run.atomic_write import write_json

    out = pathlib.Path(workdir)
    write_json(out / EVAL_FILE, dict(shape=shape, noise=list(noise), repeats=repeats, points=points, results=results))
    plot_robustness(results, out / PLOT_FILE, shape)
