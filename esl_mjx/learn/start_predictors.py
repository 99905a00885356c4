"""The no-model start predictors: drawings of a held-out demo made from the training demos and
its start point alone (``s_i`` the start of demo ``i``, ``T`` points, ``τ = t / (T − 1)``):

* ``start_pair``: the mixture ``w·demo_i + (1 − w)·demo_j`` of the pair whose segment
  ``w s_i + (1 − w) s_j`` passes nearest the start ``s_k``, with
  ``w = clip(((s_k − s_j)·(s_i − s_j)) / |s_i − s_j|², 0, 1)``;
* ``shifted_mean``: the mean demo ``m`` moved onto the start, the shift fading out toward the
  goal: ``m(t) + (1 − τ)(s_k − m(0))`` (:func:`esl_mjx.data.transplant.move_start`);
* ``shifted_nearest``: the same for the demo whose start is nearest ``s_k``;
* ``inner_prior`` (:data:`INNER_PRIOR`): the one of the three chosen by leave-one-out inside the
  training demos (:func:`choose_start_predictor`).

Used by the held-out floor (``studies.heldout_floor``), and as policies that replay them closed loop
(:mod:`esl_mjx.learn.templates`) by the pipelines' template rows and the recovery study.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data.metrics import frechet
from esl_mjx.data.transplant import move_start

__all__ = ["START_PREDICTORS", "INNER_PRIOR", "start_predictions", "choose_start_predictor"]

START_PREDICTORS = ("start_pair", "shifted_mean", "shifted_nearest")
INNER_PRIOR = "inner_prior"  # the one of START_PREDICTORS chosen by inner folds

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
