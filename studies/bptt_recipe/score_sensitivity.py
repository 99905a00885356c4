"""How rough is the score a BPTT recipe is chosen on? The validation Fréchet under tiny random moves.

The recipe (:mod:`esl_mjx.multitask.recipe_selection`) compares a fine-tuned model's closed-loop
Fréchet on a validation demo with its warm start's. If moving the trained parameters by far less
than one Adam step already moves that score by as much as a fine-tune does, the comparison selects
noise. This measures it on one run's inner fold: the warm start fitted on the training demos but
the last (as the recipe fits it), then ``draws`` perturbations per size ε,
``θ' = θ + ε z``, z ~ N(0, 1) on every leaf BPTT trains (the frozen modules of ``run.optimiser.module_lr``
stay put), each scored on the validation demo of every shape. Adam moves each trained leaf by about
its rate per step, so ε = 1e-4 is about three steps at peak 3e-5. The warm start is scored twice:
the drawing is deterministic, so any spread is the parameters'.
"""

from __future__ import annotations

import jax
import optax

from esl_mjx.learn.training import scale_by_module
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.recipe_selection import InnerFold

__all__ = ["perturbed", "score_sensitivity"]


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
    run, inner = cfg.run, InnerFold.last_of_run(cfg, lam)
    v, warm, score = inner.v, inner.warm(), inner.score
    frozen = {k: 0.0 for k, f in run.optimiser.module_lr if f == 0.0}
    keys = jax.random.split(jax.random.key(seed), len(eps) * draws).reshape(len(eps), draws)
    out = {"warm_start": [score(warm), score(warm)], "validation_demo": v, "eps": {}}
    for e, ks in zip(eps, keys):
        out["eps"][repr(e)] = [score(perturbed(warm, e, k, frozen)) for k in ks]
    return out

