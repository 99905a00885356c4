"""From a run config to a policy: the model of ``cfg.model`` (fixed parts drawn from ``cfg.seed``),
its :class:`~esl_mjx.models.policy.Policy` in dataset units, and fresh parameters.

The models know nothing of run configs (:mod:`esl_mjx.models`); this is where the two meet.
"""

from __future__ import annotations

import functools

from flax import nnx

from esl_mjx.data.windows import CHUNK, Normaliser, denormalise, normalise
from esl_mjx.learn.config import RunConfig
from esl_mjx.models.esl import ChunkReadout, EchoStateLayer, InputEmbedding, ResidualChunkReadout
from esl_mjx.models.esn import build_esn
from esl_mjx.models.feedforward import build_feedforward
from esl_mjx.models.policy import Params, Policy, split_model, with_temporal_ensembling
from esl_mjx.models.reservoir import build_reservoir

__all__ = ["build_model", "make_policy", "init_policy"]


def build_model(cfg: RunConfig) -> nnx.Module:
    """The cell module of ``cfg.model``, all fixed parts drawn from ``cfg.seed``."""
    if cfg.model in ("ff", "ff_ens"):
        return build_feedforward(cfg.reservoir.n_nodes, cfg.hidden, CHUNK, 2, seed=cfg.seed)
    r = cfg.reservoir
    res = build_reservoir(cfg.seed, r.n_nodes, r.connectivity, spectral_radius=r.spectral_radius, leak=r.leak,
                          input_scale=r.input_scale, weight_range=r.weight_range, topology=r.topology,
                          min_width=r.ell_width)
    if cfg.model == "esn":
        return build_esn(res, CHUNK, 2)
    rngs = nnx.Rngs(cfg.seed)
    if cfg.readout.kind == "linear+mlp":  # the ESN of this reservoir plus zero-initialised residual branches
        return EchoStateLayer(res, InputEmbedding(2, cfg.hidden, r.n_nodes, rngs=rngs, zero_last=True),
                              ResidualChunkReadout(r.n_nodes, cfg.hidden, CHUNK, 2, rngs=rngs))
    return EchoStateLayer(res, InputEmbedding(2, cfg.hidden, r.n_nodes, rngs=rngs),
                          ChunkReadout(r.n_nodes, cfg.hidden, CHUNK, 2, rngs=rngs))


def make_policy(cfg: RunConfig, graphdef: nnx.GraphDef) -> Policy:
    """The :class:`Policy` of ``cfg.model`` over modules of structure ``graphdef``: one object per
    structure, so the jitted rollouts keyed by it (:func:`esl_mjx.learn.rollout.make_rollout`) serve every
    seed and fold of that structure (their arrays are arguments) instead of compiling again for each."""
    ens = (cfg.ens_period, cfg.ens_m) if cfg.model == "ff_ens" else None
    return _policy(cfg.model, graphdef, ens)


@functools.lru_cache(maxsize=64)
def _policy(name: str, graphdef: nnx.GraphDef, ens: tuple | None) -> Policy:
    def cell_init(params, batch_shape):
        return nnx.merge(graphdef, params["trainable"], params["fixed"]).initialize_carry(tuple(batch_shape))

    def cell_step(params, carry, position):
        model = nnx.merge(graphdef, params["trainable"], params["fixed"])
        carry, y = model(carry, normalise(position, params["norm"]))
        return carry, denormalise(y, params["norm"])  # (..., 48, 2) dataset units

    if ens is None:
        return Policy(name, cell_init, cell_step, CHUNK)
    return with_temporal_ensembling(cell_init, cell_step, *ens)


def init_policy(cfg: RunConfig, norm: Normaliser) -> tuple[Policy, Params, nnx.GraphDef]:
    """A freshly initialised policy: (policy, params, graphdef)."""
    graphdef, trainable, fixed = split_model(build_model(cfg))
    return make_policy(cfg, graphdef), {"trainable": trainable, "fixed": fixed, "norm": norm}, graphdef
