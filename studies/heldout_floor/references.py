"""How well can any model that interpolates the training demos draw a held-out demo? Three
references per leave-one-out fold, computed from the demos alone (no model):

* ``pair_mix_oracle``: min over pairs (i, j) of the other demos and weights w ∈ {0, 0.1, …, 1} of
  Fréchet(w·demo_i + (1 − w)·demo_j, demo_k): the best time-aligned mixture of two training demos,
  chosen *with* the held-out demo (so an optimistic reference, not a model);
* ``nearest_other``: the closest single training demo (w ∈ {0, 1} of the above, so ≥ the oracle);
* ``mean_of_others``: the mean of the 6 training demos, the no-parameter predictor.

And three predictors that, like every model, see only the held-out demo's start ``s_k`` (its
first point) besides the training demos, so they are baselines rather than references
(``s_i`` the start of demo ``i``, ``T`` points, ``τ = t / (T − 1)``):

* ``start_pair``: the mixture ``w·demo_i + (1 − w)·demo_j`` of the pair whose segment
  ``w s_i + (1 − w) s_j`` passes nearest ``s_k``, with
  ``w = clip(((s_k − s_j)·(s_i − s_j)) / |s_i − s_j|², 0, 1)``;
* ``shifted_mean``: the mean demo ``m`` moved onto the start, the shift fading out toward the
  goal: ``m(t) + (1 − τ)(s_k − m(0))`` (:func:`esl_mjx.data.transplant.move_start`);
* ``shifted_nearest``: the same for the demo whose start is nearest ``s_k``;
* ``inner_prior``: the one of these three chosen, per fold, by leave-one-out inside the training
  demos (each drawn by each predictor from the others and its own start; the lowest mean Fréchet
  wins): the deployable no-model baseline, where the best of the three per shape is chosen knowing
  the held-out scores.

A model scoring near ``pair_mix_oracle`` has little left to gain by learning to interpolate
between the demonstrations; the rest of its held-out error is the variation of the unseen demo.
The names of the predictors and the reading of the floor file as table rows are the library's
(:mod:`esl_mjx.report.heldout_floor`), since the held-out tables read the file.

>>> import numpy as np
>>> t = np.linspace(0, 1, 50)[:, None]
>>> demos = np.stack([np.hstack([t, t * 0 + c]) for c in (0.0, 2.0, 1.0)])  # demo 2 = mean of 0 and 1
>>> f = fold_references(demos, 2)
>>> round(f["pair_mix_oracle"], 6), round(f["nearest_other"], 6), round(f["mean_of_others"], 6)
(0.0, 1.0, 0.0)
>>> round(f["start_pair"], 6), round(f["shifted_mean"], 6), round(f["shifted_nearest"], 6)  # these lines share no goal
(0.0, 0.0, 1.0)
>>> choose_start_predictor(demos[:2]), round(f["inner_prior"], 6)  # one other demo each: all three tie, the first wins
('start_pair', 0.0)
"""

from __future__ import annotations

import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data.metrics import frechet
from esl_mjx.report.heldout_floor import INNER_PRIOR
from esl_mjx.learn.start_predictors import choose_start_predictor, start_predictions

__all__ = ["WEIGHTS", "fold_references", "start_predictions", "choose_start_predictor", "shape_references"]

WEIGHTS = np.linspace(0.0, 1.0, 11)

_against = jax.jit(jax.vmap(frechet, in_axes=(0, None)))


def fold_references(pos: np.ndarray, k: int, weights: np.ndarray = WEIGHTS) -> dict[str, float]:
    """The three references, three start predictors and ``inner_prior`` for held-out demo ``k`` of demos ``pos`` (D, T, 2)."""
    rest = [j for j in range(pos.shape[0]) if j != k]
    mixes = np.stack([w * pos[i] + (1 - w) * pos[j] for i, j in itertools.combinations(rest, 2) for w in weights])
    target = jnp.asarray(pos[k], jnp.float32)
    preds = start_predictions(pos[rest], pos[k, 0])
    scores = {name: float(v) for name, v in zip(preds, _against(jnp.asarray(np.stack(list(preds.values())), jnp.float32), target))}
    return {"pair_mix_oracle": float(_against(jnp.asarray(mixes, jnp.float32), target).min()),
            "nearest_other": float(_against(jnp.asarray(pos[rest], jnp.float32), target).min()),
            "mean_of_others": float(_against(jnp.asarray(pos[rest].mean(0, keepdims=True), jnp.float32), target)[0]),
            **scores, INNER_PRIOR: scores[choose_start_predictor(pos[rest])]}


def shape_references(pos: np.ndarray) -> dict[str, Any]:
    """Every fold's references and their means: ``{name: {"per_fold": [...], "mean": m}}``."""
    folds = [fold_references(pos, k) for k in range(pos.shape[0])]
    return {name: {"per_fold": [f[name] for f in folds], "mean": float(np.mean([f[name] for f in folds]))}
            for name in folds[0]}
