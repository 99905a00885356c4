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
from esl_mjx.data.transplant import move_start
from esl_mjx.report.heldout_floor import INNER_PRIOR, START_PREDICTORS

__all__ = ["WEIGHTS", "fold_references", "start_predictions", "choose_start_predictor", "shape_references"]

WEIGHTS = np.linspace(0.0, 1.0, 11)

_against = jax.jit(jax.vmap(frechet, in_axes=(0, None)))


def start_predictions(rest: np.ndarray, start: np.ndarray) -> dict[str, np.ndarray]:
    """The three start-conditioned drawings (module docstring) of training demos ``rest`` (D, T, 2)
    for a drawing that starts at ``start`` (2,): ``{name: (T, 2)}``.

    >>> rest = np.stack([np.zeros((3, 2)), np.full((3, 2), 2.0)])
    >>> {k: v[0].tolist() for k, v in start_predictions(rest, np.array([0.5, 0.5])).items()}
    {'start_pair': [0.5, 0.5], 'shifted_mean': [0.5, 0.5], 'shifted_nearest': [0.5, 0.5]}
    """
    s = rest[:, 0]
    best = None if rest.shape[0] > 1 else (0.0, rest[0])  # one demo: the "pair" is that demo
    for i, j in itertools.combinations(range(rest.shape[0]), 2):
        d = s[i] - s[j]
        w = float(np.clip((start - s[j]) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
        r = float(np.linalg.norm(w * s[i] + (1 - w) * s[j] - start))
        if best is None or r < best[0]:
            best = (r, w * rest[i] + (1 - w) * rest[j])
    near = rest[int(np.argmin(np.linalg.norm(s - start, axis=1)))]
    return {"start_pair": best[1], "shifted_mean": move_start(rest.mean(0), start),
            "shifted_nearest": move_start(near, start)}


def choose_start_predictor(train: np.ndarray) -> str:
    """The name in :data:`START_PREDICTORS` whose drawings of each of ``train`` (D ≥ 2, T, 2) from
    its own start, made from the other D − 1 demos, have the lowest mean Fréchet (ties: the first)."""
    scores = np.zeros(len(START_PREDICTORS))
    for i in range(train.shape[0]):
        preds = start_predictions(np.delete(train, i, axis=0), train[i, 0])
        drawn = jnp.asarray(np.stack([preds[name] for name in START_PREDICTORS]), jnp.float32)
        scores += np.asarray(_against(drawn, jnp.asarray(train[i], jnp.float32)))
    return START_PREDICTORS[int(np.argmin(scores))]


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
