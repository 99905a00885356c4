"""How well can any model that interpolates the training demos draw a held-out demo? Three
references per leave-one-out fold, computed from the demos alone (no model):

* ``pair_mix_oracle``: min over pairs (i, j) of the other demos and weights w ∈ {0, 0.1, …, 1} of
  Fréchet(w·demo_i + (1 − w)·demo_j, demo_k): the best time-aligned mixture of two training demos,
  chosen *with* the held-out demo (so an optimistic reference, not a model);
* ``nearest_other``: the closest single training demo (w ∈ {0, 1} of the above, so ≥ the oracle);
* ``mean_of_others``: the mean of the 6 training demos, the no-parameter predictor.

A model scoring near ``pair_mix_oracle`` has little left to gain by learning to interpolate
between the demonstrations; the rest of its held-out error is the variation of the unseen demo.

>>> import numpy as np
>>> t = np.linspace(0, 1, 50)[:, None]
>>> demos = np.stack([np.hstack([t, t * 0 + c]) for c in (0.0, 2.0, 1.0)])  # demo 2 = mean of 0 and 1
>>> f = fold_references(demos, 2)
>>> round(f["pair_mix_oracle"], 6), round(f["nearest_other"], 6), round(f["mean_of_others"], 6)
(0.0, 1.0, 0.0)
"""

from __future__ import annotations

import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data.metrics import frechet

__all__ = ["WEIGHTS", "fold_references", "shape_references"]

WEIGHTS = np.linspace(0.0, 1.0, 11)

_against = jax.jit(jax.vmap(frechet, in_axes=(0, None)))


def fold_references(pos: np.ndarray, k: int, weights: np.ndarray = WEIGHTS) -> dict[str, float]:
    """The three references for held-out demo ``k`` of demos ``pos`` (D, T, 2)."""
    rest = [j for j in range(pos.shape[0]) if j != k]
    mixes = np.stack([w * pos[i] + (1 - w) * pos[j] for i, j in itertools.combinations(rest, 2) for w in weights])
    target = jnp.asarray(pos[k], jnp.float32)
    return {"pair_mix_oracle": float(_against(jnp.asarray(mixes, jnp.float32), target).min()),
            "nearest_other": float(_against(jnp.asarray(pos[rest], jnp.float32), target).min()),
            "mean_of_others": float(_against(jnp.asarray(pos[rest].mean(0, keepdims=True), jnp.float32), target)[0])}


def shape_references(pos: np.ndarray) -> dict[str, Any]:
    """Every fold's references and their means: ``{name: {"per_fold": [...], "mean": m}}``."""
    folds = [fold_references(pos, k) for k in range(pos.shape[0])]
    return {name: {"per_fold": [f[name] for f in folds], "mean": float(np.mean([f[name] for f in folds]))}
            for name in folds[0]}
