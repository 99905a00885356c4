"""How rough is the score a BPTT recipe is chosen on? The validation Fréchet under tiny random moves.

The recipe (:mod:`esl_mjx.multitask.recipe_selection`) compares a fine-tuned model's closed-loop
Fréchet on a validation demo with its warm start's. If moving the trained parameters by far less
than one Adam step already moves that score by as much as a fine-tune does, the comparison selects
noise. This measures it on one run's inner fold: the warm start fitted on the training demos but
the last (as the recipe fits it), then ``draws`` perturbations per size ε,
``θ' = θ + ε z``, z ~ N(0, 1) on every leaf BPTT trains (the frozen modules of ``run.module_lr``
stay put), each scored on the validation demo of every shape. Adam moves each trained leaf by about
its rate per step, so ε = 1e-4 is about three steps at peak 3e-5. The warm start is scored twice:
the drawing is deterministic, so any spread is the parameters'.
"""

from __future__ import annotations

import jax
import numpy as np
import optax
from flax import nnx

from esl_mjx.learn.protocol import split
from esl_mjx.learn.training import scale_by_module
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import evaluate_drawings, make_params
from esl_mjx.multitask.model import init_multitask, make_multitask_policy
from esl_mjx.multitask.ridge_selection import inner_data

__all__ = ["perturbed", "score_sensitivity", "sensitivity_table"]


def perturbed(trainable, eps: float, key: jax.Array, frozen: dict[str, float]):
    """``trainable + eps z`` (z standard normal per leaf), zero on the leaves ``frozen`` names (factor 0).

    >>> import jax.numpy as jnp
    >>> t = {"readout": {"linear": jnp.zeros(3), "mlp": jnp.zeros(3)}}
    >>> p = perturbed(t, 1.0, jax.random.key(0), {"readout.linear": 0.0})
    >>> float(jnp.abs(p["readout"]["linear"]).max()), bool(jnp.abs(p["readout"]["mlp"]).min() > 0)
    (0.0, True)
    """
    leaves, treedef = jax.tree.flatten(trainable)
    keys = jax.random.split(key, len(leaves))
    noise = treedef.unflatten([eps * jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves)])
    noise = scale_by_module(frozen).update(noise, optax.EmptyState())[0]
    return optax.apply_updates(trainable, noise)


def score_sensitivity(cfg: MultiTaskConfig, lam: float, eps: tuple[float, ...], draws: int, seed: int = 0) -> dict:
    """``{"warm_start": [s, s again], "validation_demo": v, "eps": {ε: [draws scores]}}`` for ``cfg``
    at λ ``lam`` (a config with nothing left to choose: :func:`esl_mjx.multitask.pipeline.chosen_config`)."""
    run = cfg.run
    data = mtt.prepare_data(cfg, train_idx=split(run.protocol, run.fold)[0])
    v = data.train_ids.shape[1] - 1
    sub, val = inner_data(cfg, data, v), mtt.training_demos(data)[:, v:v + 1]
    graphdef, trainable, fixed = init_multitask(cfg)
    model = mtt.warm_start_esl(nnx.merge(graphdef, trainable, fixed), sub, lam, run.input_noise,
                               run.noise_from_window, seed=run.seed)
    warm = nnx.split(model, nnx.Param, ...)[1]
    policy = make_multitask_policy(cfg, graphdef)

    def score(tr) -> float:
        params = make_params(run.model, graphdef, tr, fixed, data.norm, sub.images)
        return float(evaluate_drawings(policy, params, val, cfg.shapes)["frechet"].mean())

    frozen = {k: 0.0 for k, f in run.module_lr if f == 0.0}
    keys = jax.random.split(jax.random.key(seed), len(eps) * draws).reshape(len(eps), draws)
    out = {"warm_start": [score(warm), score(warm)], "validation_demo": v, "eps": {}}
    for e, ks in zip(eps, keys):
        out["eps"][repr(e)] = [score(perturbed(warm, e, k, frozen)) for k in ks]
    return out


def sensitivity_table(records: list[dict]) -> str:
    """One Markdown row per (record, ε): the warm start's score and the relative changes.

    >>> print(sensitivity_table([{"run": "r", "fold": 0, "validation_demo": 5, "warm_start": [2.0, 2.0],
    ...                           "eps": {"0.001": [2.2, 1.9]}}]))
    | run | fold | validation demo | warm start (twice) | ε | draws | mean abs. change | range |
    |---|---|---|---|---|---|---|---|
    | r | 0 | 5 | 2.000, 2.000 | 0.001 | 2 | 7.5% | -5.0% .. +10.0% |
    """
    lines = ["| run | fold | validation demo | warm start (twice) | ε | draws | mean abs. change | range |",
             "|---|---|---|---|---|---|---|---|"]
    for r in records:
        s0 = r["warm_start"][0]
        for e, xs in r["eps"].items():
            ch = np.asarray(xs) / s0 - 1
            lines.append(f"| {r['run']} | {r['fold']} | {r['validation_demo']} | {s0:.3f}, {r['warm_start'][1]:.3f} "
                         f"| {e} | {len(xs)} | {100 * np.abs(ch).mean():.1f}% | {100 * ch.min():+.1f}% .. "
                         f"{100 * ch.max():+.1f}% |")
    return "\n".join(lines)
