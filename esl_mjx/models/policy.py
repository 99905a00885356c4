"""One closed-loop interface over every model (ESL, ESN, FF, FF + ensembling).

A :class:`Policy` is a pair of pure functions plus the number of points executed per query:

    carry = policy.init_carry(params, batch_shape)
    carry, chunk = policy.policy_step(params, carry, position)   # (..., 2) -> (..., 48, 2)

Positions and chunks are in dataset units. ``params`` is a pytree
``{"trainable": nnx.State, "fixed": nnx.State, "norm": Normaliser}`` passed as an argument,
never closed over, so a caller can put ``policy_step`` inside ``lax.scan`` (e.g. beside an
MJX simulator) and take ``jax.grad`` w.r.t. ``params["trainable"]`` alone. Only the first
``policy.stride`` points of each chunk are executed before the next query (48, or the
ensembling period).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
from flax import nnx

from esl_mjx.models import temporal_ensemble as te
from esl_mjx.models.esl import ChunkReadout, EchoStateLayer, Fixed, InputEmbedding, ResidualChunkReadout
from esl_mjx.models.esn import build_esn
from esl_mjx.models.feedforward import build_feedforward
from esl_mjx.models.reservoir import build_reservoir
from esl_mjx.learn.config import RunConfig
from esl_mjx.data.windows import CHUNK, Normaliser, denormalise, normalise

__all__ = ["Params", "Policy", "build_model", "make_policy", "with_temporal_ensembling", "init_policy", "split_model", "count_trainable"]

Params = dict[str, Any]  # {"trainable": nnx.State, "fixed": nnx.State, "norm": Normaliser}


class Policy(NamedTuple):
    """Pure closed-loop functions of one model; see the module docstring."""

    name: str
    init_carry: Callable[[Params, tuple[int, ...]], Any]
    policy_step: Callable[[Params, Any, jax.Array], tuple[Any, jax.Array]]
    stride: int  # points of each chunk executed before the next query


def build_model(cfg: RunConfig) -> nnx.Module:
    """The cell module of ``cfg.model``, all fixed parts drawn from ``cfg.seed``."""
    if cfg.model in ("ff", "ff_ens"):
        return build_feedforward(cfg.n_nodes, cfg.hidden, CHUNK, 2, seed=cfg.seed)
    res = build_reservoir(cfg.seed, cfg.n_nodes, cfg.connectivity, spectral_radius_=cfg.spectral_radius,
                          leak=cfg.leak, input_scale=cfg.input_scale, weight_range=cfg.weight_range,
                          topology=cfg.topology)
    if cfg.model == "esn":
        return build_esn(res, CHUNK, 2)
    rngs = nnx.Rngs(cfg.seed)
    if cfg.readout == "linear+mlp":  # the ESN of this reservoir plus zero-initialised residual branches
        return EchoStateLayer(res, InputEmbedding(2, cfg.hidden, cfg.n_nodes, rngs=rngs, zero_last=True),
                              ResidualChunkReadout(cfg.n_nodes, cfg.hidden, CHUNK, 2, rngs=rngs))
    return EchoStateLayer(res, InputEmbedding(2, cfg.hidden, cfg.n_nodes, rngs=rngs),
                          ChunkReadout(cfg.n_nodes, cfg.hidden, CHUNK, 2, rngs=rngs))


def split_model(model: nnx.Module) -> tuple[nnx.GraphDef, nnx.State, nnx.State]:
    """(graphdef, trainable ``nnx.Param`` state, :class:`Fixed` state)."""
    return nnx.split(model, nnx.Param, Fixed)


def count_trainable(params: Params) -> int:
    return sum(x.size for x in jax.tree.leaves(params["trainable"]))


def make_policy(cfg: RunConfig, graphdef: nnx.GraphDef) -> Policy:
    """The :class:`Policy` of ``cfg.model`` over modules of structure ``graphdef``."""

    def cell_init(params, batch_shape):
        return nnx.merge(graphdef, params["trainable"], params["fixed"]).initialize_carry(tuple(batch_shape))

    def cell_step(params, carry, position):
        model = nnx.merge(graphdef, params["trainable"], params["fixed"])
        carry, y = model(carry, normalise(position, params["norm"]))
        return carry, denormalise(y, params["norm"])  # (..., 48, 2) dataset units

    if cfg.model != "ff_ens":
        return Policy(cfg.model, cell_init, cell_step, CHUNK)
    return with_temporal_ensembling(cell_init, cell_step, cfg.ens_period, cfg.ens_m)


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


def init_policy(cfg: RunConfig, norm: Normaliser) -> tuple[Policy, Params, nnx.GraphDef]:
    """A freshly initialised policy: (policy, params, graphdef)."""
    graphdef, trainable, fixed = split_model(build_model(cfg))
    return make_policy(cfg, graphdef), {"trainable": trainable, "fixed": fixed, "norm": norm}, graphdef
