"""Evaluate trained runs deployed on the simulated Panda under joint noise.

    python -m eval.sim --runs DIR... --shape S --noise 0,0.005,0.01,0.02,0.05 --workdir OUT
        [--repeats 4] [--points 1000] [--model-xml PATH] [--seed 0]

Each run directory (``train.lasa`` or ``train.sim``) is labelled by its model and mode
(``ESL (kinematic)``, ``ESL (end to end)``, ``FF``, ``FF + Ens``, ``ESN``); runs with the
same label (seeds) are pooled. Every demo is drawn ``repeats`` times per noise level in
the closed loop through the arm (:mod:`esl_mjx.sim.closed_loop`), and the pen trace is scored
against its demo with :mod:`esl_mjx.data.metrics` (Fréchet; mean squared jerk and velocity
DTW at the dataset's dt). Writes ``OUT/sim_eval.json`` (label -> sigma -> stats) and
``OUT/sim_robustness.png`` (Fréchet vs sigma, one curve per label), both atomically.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import EslMjxError, InvalidConfigError

__all__ = ["run_label", "evaluate_policy", "format_level", "evaluate_runs", "merge_results", "plot_robustness", "main"]

_NAMES = {"esl": "ESL", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ens"}
_LOOPS: dict = {}  # structure key -> (policy, jitted closed loop): one compile per architecture


def run_label(run_dir) -> tuple[str, str]:
    """``(label, mode)`` of a run directory, from ``sim_config.json`` if present (else kinematic)."""
    from esl_mjx.learn.checkpoint import read_config

    cfg = read_config(run_dir)
    sim = pathlib.Path(run_dir) / "sim_config.json"
    sim_cfg = json.loads(sim.read_text()) if sim.is_file() else {}
    mode = sim_cfg.get("mode", "kinematic")
    name = _NAMES[cfg.model]
    if mode == "end_to_end":  # fine-tunes at different learning rates are different models
        mods = "+".join(sim_cfg.get("train_modules") or ())
        what = ", ".join(x for x in (mods, f"lr {sim_cfg['lr_peak']:g}" if "lr_peak" in sim_cfg else "") if x)
        name += f" (end to end, {what})" if what else " (end to end)"
    elif cfg.model == "esl":
        name += " (kinematic)"
    return name, mode


def _loop(policy, cfg, writer, queries):
    import jax

    from esl_mjx.sim.closed_loop import make_closed_loop

    key = (cfg.model, cfg.n_nodes, cfg.hidden, cfg.ens_period, cfg.ens_m, id(writer), queries)
    if key not in _LOOPS:
        fn = make_closed_loop(policy, writer, queries)
        metric = jax.jit(jax.vmap(_scores, in_axes=(0, 0, None)), static_argnums=2)
        _LOOPS[key] = (fn, metric)
    return _LOOPS[key]


def _scores(pen, demo, dt):
    from esl_mjx.data import metrics

    return metrics.frechet(pen, demo), metrics.mean_squared_jerk(pen, dt), metrics.dtw_velocity(pen, demo, dt)


def evaluate_policy(policy, params, cfg, writer, demos, dt: float, noise, repeats: int = 1, points: int = 1000,
                    seed: int = 0) -> dict:
    """Scores of one policy on the arm: ``{sigma: {frechet_mean, frechet_std, jerk, dtw_velocity, ...}}``.

    demos (D, T, 2); each is drawn ``repeats`` times per sigma (``D * repeats`` arms, one batch).
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    from esl_mjx.sim.closed_loop import sim_queries

    demos = np.asarray(demos, np.float32)[:, :points]
    queries = sim_queries(points, policy.stride)
    fn, metric = _loop(policy, cfg, writer, queries)
    idx = np.tile(np.arange(len(demos)), repeats)
    starts, refs = jnp.asarray(demos[idx, 0]), jnp.asarray(demos[idx])
    out = {}
    for i, sigma in enumerate(noise):
        wp = writer.params(qpos_noise=float(sigma))
        keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), len(idx))
        tr = fn(params, wp, keys, starts)
        drawn, off = np.asarray(tr.drawn), np.asarray(tr.unreachable)
        pen = jnp.where(jnp.asarray(drawn)[:, None, None], tr.pen, refs[:, :1])  # diverged arms: not scored
        fr, jerk, dtwv = (np.asarray(a) for a in metric(pen, refs, float(dt)))
        # Scores are over every arm with a finite trace, those that left the board included (that
        # is their drawing); when none has one there is no score (None), not the Fréchet of a
        # placeholder trace. frechet_on_board_mean: the arms that never left it (the mean that
        # sessions 1-3 reported).
        on = drawn & ~off
        out[f"{float(sigma):g}"] = dict(
            sigma=float(sigma), frechet=fr[drawn].tolist(), on_board=on[drawn].tolist(), frechet_mean=_stat(fr[drawn]),
            frechet_std=_stat(fr[drawn], np.std), jerk=_stat(jerk[drawn]), dtw_velocity=_stat(dtwv[drawn]),
            frechet_on_board_mean=_stat(fr[on]), arms=int(len(idx)), diverged_arms=int((~drawn).sum()),
            unreachable_arms=int((drawn & off).sum()))
    return out


def _stat(x, fn=None):
    """``fn(x)`` (default the mean) as a float, or ``None`` for an empty array (no arm to score)."""
    import numpy as np

    return float((fn or np.mean)(x)) if len(x) else None


def format_level(v: dict) -> str:
    """One noise level's scores in a line: ``mean±std (N div., M off board)``, or ``all diverged``.

    >>> format_level(dict(frechet_mean=2.5, frechet_std=0.25, diverged_arms=0, unreachable_arms=3))
    '2.500±0.250 (3 off board)'
    """
    if v["frechet_mean"] is None:
        return "all diverged"
    notes = [f"{v[k]} {what}" for k, what in (("diverged_arms", "div."), ("unreachable_arms", "off board")) if v.get(k)]
    return f"{v['frechet_mean']:.3f}±{v['frechet_std']:.3f}" + (f" ({', '.join(notes)})" if notes else "")


def evaluate_runs(runs, shape: str, noise, repeats: int, points: int, writer, seed: int = 0) -> dict:
    """``{label: {sigma: pooled stats, "runs": [...]}}`` over the run directories."""
    import numpy as np

    from esl_mjx.data import lasa
    from esl_mjx.learn.checkpoint import load_policy

    data = lasa.load(shape)
    per_label: dict = {}
    for run in runs:
        label, mode = run_label(run)
        policy, params, cfg = load_policy(run)
        if lasa.resolve_name(cfg.shape) != data.name:
            raise InvalidConfigError(f"run {str(run)!r} was trained on {cfg.shape!r}, not {data.name!r}")
        res = evaluate_policy(policy, params, cfg, writer, data.pos, data.dt, noise, repeats, points, seed)
        per_label.setdefault(label, []).append((str(run), cfg.seed, res))
    out = {}
    for label, items in per_label.items():
        entry = {"runs": [r for r, _, _ in items], "seeds": [s for _, s, _ in items]}
        for key in items[0][2]:
            fr = np.concatenate([np.asarray(res[key]["frechet"], np.float64) for _, _, res in items])
            on = np.concatenate([np.asarray(res[key]["on_board"], bool) for _, _, res in items])
            scored = [res[key] for _, _, res in items if res[key]["frechet_mean"] is not None]
            # Per-arm scores in run order (arm i of every run met the same noise keys): paired comparisons.
            entry[key] = dict(sigma=items[0][2][key]["sigma"], frechet=fr.tolist(), on_board=on.tolist(),
                              frechet_mean=_stat(fr),
                              frechet_std=_stat(fr, np.std),
                              frechet_seed_means=[res[key]["frechet_mean"] for _, _, res in items],
                              jerk=_stat([r["jerk"] for r in scored]),
                              dtw_velocity=_stat([r["dtw_velocity"] for r in scored]),
                              frechet_on_board_mean=_stat(fr[on]),
                              arms=int(sum(res[key]["arms"] for _, _, res in items)),
                              diverged_arms=int(sum(res[key]["diverged_arms"] for _, _, res in items)),
                              unreachable_arms=int(sum(res[key]["unreachable_arms"] for _, _, res in items)))
        out[label] = entry
    return out


def plot_robustness(results: dict, path, shape: str) -> None:
    """Fréchet (mean ± std) vs joint-noise sigma, one curve per label; PNG written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from esl_mjx.run.atomic_write import atomic_path

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    for label, entry in results.items():
        levels = [v for k, v in entry.items() if isinstance(v, dict) and v["frechet_mean"] is not None]
        s = [v["sigma"] for v in levels]
        m = [v["frechet_mean"] for v in levels]
        e = [v["frechet_std"] for v in levels]
        ax.errorbar(s, m, yerr=e, marker="o", capsize=3, label=label)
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
            d = json.loads(pathlib.Path(path).read_text())
        except (OSError, ValueError) as e:
            raise InvalidConfigError(f"--merge: cannot read {str(path)!r}: {e}") from None
        key = (d.get("shape"), d.get("noise"), d.get("points"))
        if d.get("shape") != shape or (ref is not None and key != ref):
            raise InvalidConfigError(f"--merge: {str(path)!r} has shape/noise/points {key}, expected {ref or shape}")
        ref = key
        res.update(d["results"])
    return res, list(ref[1])


def _floats(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InvalidConfigError(f"--noise must be comma-separated numbers, got {text!r}") from None
    if not vals or any(not v >= 0 for v in vals):
        raise InvalidConfigError(f"--noise needs one or more values >= 0, got {text!r}")
    return vals


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.sim", description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", default=None)
    p.add_argument("--merge", nargs="+", default=None, metavar="SIM_EVAL_JSON",
                   help="instead of --runs: combine earlier sim_eval.json files (same shape, noise, points)")
    p.add_argument("--shape", required=True)
    p.add_argument("--noise", default="0,0.005,0.01,0.02,0.05")
    p.add_argument("--workdir", required=True)
    p.add_argument("--repeats", type=int, default=4)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model-xml", default=None)
    args = p.parse_args(argv)
    try:
        from esl_mjx.run.atomic_write import write_json
        from esl_mjx.data.lasa import resolve_name
        from train.sim_configs import build_writer

        shape, noise = resolve_name(args.shape), _floats(args.noise)
        if (args.runs is None) == (args.merge is None):
            raise InvalidConfigError("give exactly one of --runs and --merge")
        if args.merge:
            res, noise = merge_results(args.merge, shape)
        else:
            writer = build_writer(args.model_xml)
            res = evaluate_runs(args.runs, shape, noise, args.repeats, args.points, writer, args.seed)
        out = pathlib.Path(args.workdir)
        write_json(out / "sim_eval.json", dict(shape=shape, noise=noise, repeats=args.repeats,
                                                points=args.points, results=res))
        plot_robustness(res, out / "sim_robustness.png", shape)
    except EslMjxError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for label, entry in res.items():
        print(f"{label:20s} " + "  ".join(f"σ={k}: {format_level(v)}" for k, v in entry.items() if isinstance(v, dict)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
