"""One closed-loop interface over every model (ESL, ESN, FF, FF + ensembling).

A :class:`Policy` is a pair of pure functions plus the number of points executed per query:

    carry = policy.init_carry(params, batch_shape)
    carry, chunk = policy.policy_step(params, carry, position)   # (..., 2) -> (..., 48, 2)

Positions and chunks are in dataset units. ``params`` is a pytree
``{"trainable": nnx.State, "fixed": nnx.State, "norm": Normaliser}`` passed as an argument,
never closed over, so a caller can put ``policy_step`` inside ``lax.scan`` (e.g. beside an
MJX simulator) and take ``jax.grad`` w.r.t. ``params["trainable"]`` alone. Only the first
``policy.stride`` points of each chunk are executed before the next query (48, or the
ensembling period). A run config becomes a policy in :mod:`esl_mjx.learn.policies`.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
from flax import nnx

from esl_mjx.data.windows import CHUNK
from esl_mjx.models import temporal_ensemble as te
from esl_mjx.models.esl import Fixed

__all__ = ["Params", "Policy", "with_temporal_ensembling", "split_model", "count_trainable"]

Params = dict[str, Any]  # {"trainable": nnx.State, "fixed": nnx.State, "norm": Normaliser}


class Policy(NamedTuple):
    """Pure closed-loop functions of one model; see the module docstring."""

    name: str
    init_carry: Callable[[Params, tuple[int, ...]], Any]
    policy_step: Callable[[Params, Any, jax.Array], tuple[Any, jax.Array]]
    stride: int  # points of each chunk executed before the next query


def split_model(model: nnx.Module) -> tuple[nnx.GraphDef, nnx.State, nnx.State]:
    """(graphdef, trainable ``nnx.Param`` state, :class:`Fixed` state)."""
    return nnx.split(model, nnx.Param, Fixed)


def count_trainable(params: Params) -> int:
    return sum(x.size for x in jax.tree.leaves(params["trainable"]))


def with_temporal_ensembling(cell_init: Callable, cell_step: Callable, period: int, m: float) -> Policy:
    """ACT temporal ensembling over a chunking cell: query every ``period`` points, execute the
    exp(−m·i)-weighted average of every chunk that covers each step (:mod:`temporal_ensemble`)."""
    history = te.history_length(CHUNK, period)

    def ens_init(params, batch_shape):
        return cell_init(params, batch_shape), te.init_state(tuple(batch_shape), history, CHUNK, 2)

    def ens_step(params, carry, position):
        inner, ens = carry
        inner, chunk = cell_step(params, inner, position)
        ens, out = te.update(ens, chunk, period, m)
        return (inner, ens), out

    return Policy("ff_ens", ens_init, ens_step, period)
