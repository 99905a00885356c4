"""The no-model templates as policies: a start predictor (:mod:`esl_mjx.learn.start_predictors`)
drawn closed loop, so that it runs through the same evaluation code as every model.

At query 0 the policy reads the pen's start ``s`` and forms the predictor's curve ``c_s`` (T, 2) from
the training demos; at query ``k`` it replays ``c_s``'s displacements from wherever the pen is,

    chunk_k(i) = p_k + c_s(k σ + i) − c_s(k σ),   i = 1..σ,

``p_k`` the fed position, ``σ`` the stride, ``c_s`` held at its last point past its end. Drawn from
``s`` without a push or noise it reproduces ``c_s``, the predictor's drawing; a push ``δ`` moves every
later point by ``δ``, so ρ_tail = ρ_end = 1 (:mod:`esl_mjx.learn.push`) come out of the evaluation,
not out of a definition; feedback noise adds up as in any open-loop replay. ``inner_prior`` is the
predictor that the training demos' own leave-one-out picks (:func:`choose_start_predictor`).

>>> rest = np.stack([np.linspace([0.0, 0.0], [4.0, 0.0], 9), np.linspace([0.0, 2.0], [4.0, 0.0], 9)])
>>> pol, par, _ = template_policy(rest, "shifted_mean", stride=4)
>>> from esl_mjx.learn.rollout import rollout
>>> [round(float(x), 3) for x in rollout(pol, par, jnp.array([0.0, 1.0]), 2)[:, 1]]
[1.0, 0.875, 0.75, 0.625, 0.5, 0.375, 0.25, 0.125, 0.0]
"""

from __future__ import annotations

import functools
import itertools
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import lasa
from esl_mjx.data.transplant import move_start
from esl_mjx.data.windows import CHUNK
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import EvaluationConfig
from esl_mjx.learn.evaluation import evaluate, evaluate_as_configured
from esl_mjx.learn.protocol import split
from esl_mjx.learn.start_predictors import INNER_PRIOR, START_PREDICTORS, choose_start_predictor
from esl_mjx.models.policy import Params, Policy

__all__ = ["TEMPLATES", "start_curve", "template_policy", "template_run"]

TEMPLATES: tuple[str, ...] = (*START_PREDICTORS, INNER_PRIOR)


def _first_min(d: jax.Array) -> jax.Array:
    """The first index whose value is within float32 rounding of the smallest: the NumPy reference's
    ``argmin`` in float64 where values tie exactly (demos that start at one point), which float32 alone
    would break at random."""
    m = jnp.min(d)
    return jnp.argmax(d <= m + 1e-5 * (1.0 + jnp.abs(m)))


def start_curve(rest: jax.Array, name: str, start: jax.Array) -> jax.Array:
    """Predictor ``name`` of :data:`START_PREDICTORS` from training demos ``rest`` (D, T, 2) for a drawing
    that starts at ``start`` (..., 2): (..., T, 2), starting there. JAX; the NumPy reference is
    :func:`esl_mjx.learn.start_predictors.start_predictions` (equal to float32 rounding, a test), except
    that ``start_pair``'s mixture, which starts where the pair's starts mix (up to the segment's distance
    from ``start`` away), is moved onto ``start`` as the other two are (``move_start``): a policy draws
    from the pen."""
    if name == "shifted_mean":
        one = lambda s: move_start(rest.mean(0), s)
    elif name == "shifted_nearest":
        one = lambda s: move_start(rest[_first_min(jnp.linalg.norm(rest[:, 0] - s, axis=-1))], s)
    elif name == "start_pair":
        pairs = jnp.array(list(itertools.combinations(range(rest.shape[0]), 2)), jnp.int32).reshape(-1, 2)
        if not len(pairs):  # one demo: the "pair" is that demo
            return jnp.vectorize(lambda s: move_start(rest[0], s), signature="(2)->(t,2)")(start)
        si, sj = rest[pairs[:, 0], 0], rest[pairs[:, 1], 0]

        def one(s):
            d = si - sj
            w = jnp.clip(jnp.sum((s - sj) * d, -1) / jnp.maximum(jnp.sum(d * d, -1), 1e-12), 0.0, 1.0)
            b = _first_min(jnp.linalg.norm(w[:, None] * si + (1 - w[:, None]) * sj - s, axis=-1))
            return move_start(w[b] * rest[pairs[b, 0]] + (1 - w[b]) * rest[pairs[b, 1]], s)
    else:
        raise InvalidConfigError(f"start predictor {name!r}: valid: {', '.join(START_PREDICTORS)}")
    return jnp.vectorize(one, signature="(2)->(t,2)")(start)


@functools.cache
def _policy(name: str, stride: int) -> Policy:
    """One policy object per (predictor, stride): the jitted rollouts of every fold share its compile."""
    def init_carry(params, batch_shape):
        return jnp.zeros(tuple(batch_shape), jnp.int32), jnp.zeros((*batch_shape, 2), jnp.float32)

    def policy_step(params, carry, position):
        k, start = carry
        start = jnp.where((k == 0)[..., None], position, start)  # the pen's start, read at query 0
        c = start_curve(params["rest"], name, start)  # (..., T, 2)
        idx = jnp.minimum(k[..., None] * stride + jnp.arange(stride + 1), c.shape[-2] - 1)  # (..., σ + 1)
        pts = jnp.take_along_axis(c, idx[..., None], axis=-2)  # (..., σ + 1, 2)
        return (k + 1, start), position[..., None, :] + pts[..., 1:, :] - pts[..., :1, :]

    return Policy(f"template_{name}", init_carry, policy_step, stride)


def template_policy(train_pos: np.ndarray, name: str, stride: int = CHUNK) -> tuple[Policy, Params, str]:
    """``(policy, params, predictor)``: the template ``name`` of :data:`TEMPLATES` made from training demos
    ``train_pos`` (D, T, 2), dataset units; ``inner_prior`` resolves to the predictor the demos'
    leave-one-out picks (``predictor``: the resolved name)."""
    if name not in TEMPLATES:
        raise InvalidConfigError(f"template {name!r}: valid: {', '.join(TEMPLATES)}")
    train_pos = np.asarray(train_pos, np.float32)
    predictor = choose_start_predictor(train_pos) if name == INNER_PRIOR else name
    return _policy(predictor, stride), {"rest": jnp.asarray(train_pos)}, predictor


def template_run(name: str, shape: str, protocol: str = "heldout", fold: int | None = 0,
                 evaluation: EvaluationConfig = EvaluationConfig(), seed: int = 0) -> dict[str, Any]:
    """The metrics of template ``name`` on one training set of ``shape``, keyed as a pipeline run's
    ``metrics.json`` (:func:`esl_mjx.learn.pipeline.train_and_evaluate`; 0 steps, ``predictor`` the resolved
    start predictor), scored as a pipeline run is (:func:`~esl_mjx.learn.evaluation.evaluate_as_configured`)."""
    data = lasa.load(shape)
    train_idx, scored_idx = split(protocol, fold, data.pos.shape[0])
    train_pos, scored_pos = data.pos[list(train_idx)], data.pos[list(scored_idx)]
    t0 = time.perf_counter()
    policy, params, predictor = template_policy(train_pos, name)
    result, _ = evaluate_as_configured(policy, params, scored_pos, data.dt, evaluation, seed)
    metrics = {"model": name, "predictor": predictor, "shape": data.name, "seed": seed,
               "protocol": protocol, "fold": fold, "scored_demos": list(scored_idx), **result,
               "train_seconds": time.perf_counter() - t0, "steps": 0, "clipped_steps": 0}
    if protocol == "heldout":
        on_train, _ = evaluate(policy, params, train_pos, data.dt, noise_scales=(), latency_repeats=1, seed=seed)
        metrics["training_demos_frechet_mean"] = on_train["frechet_mean"]
    return metrics
