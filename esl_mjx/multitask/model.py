"""The paper's multi-task architecture (Fig. 1): one model draws every character.

    pen u (..., 2) ─ MLP ───────────────┐ token 0 (..., d)
    image (S, H, W, 1) ─ ResNet ────────┤ token 1 (S, 1, d)   (once per shape, not per step)
                                        ▼
              + token-type embedding ─ self-attention blocks ─ concat (..., 2d) ─ Linear ─ f_θ (..., N)
    I(t) = W_in u + f_θ(u, image);  x(t) = (1-α) x + α tanh(I + W x);  chunk = g_θ(x) (..., 48, 2)

:class:`MultiTaskConditioner` is the ``embed(u, task)`` module of the ESL engineer's
:class:`~esl_mjx.models.esl.EchoStateLayer` (ESL) and :class:`~esl_mjx.models.feedforward.FeedForward`
(FF, FF + ensembling); its ``task`` argument is the image token from :meth:`encode`, so
the ResNet runs once per shape per training step and once per drawing. The ESN baseline
has no learnable input map: it takes the task as a one-hot vector appended to ``u``
(``W_in`` is (N, 2 + S)) and keeps the ridge readout.

Every model is then a :class:`~esl_mjx.models.policy.Policy` over params
``{"trainable", "fixed", "norm", "task"}`` where ``task`` is (S, 1, d) image tokens or
(S, 1, S) one-hots, broadcast against positions (S, D, 2): one rollout draws all shapes.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.multitask.attention import AttentionStack
from esl_mjx.models.esl import ChunkReadout, EchoStateLayer, Mlp, ResidualChunkReadout
from esl_mjx.models.esn import LinearReadout, ZeroEmbedding
from esl_mjx.models.feedforward import FeedForward
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.models.policy import Params, Policy, split_model, with_temporal_ensembling
from esl_mjx.models.reservoir import build_reservoir
from esl_mjx.multitask.resnet import ResNet
from esl_mjx.data.windows import CHUNK, denormalise, normalise

__all__ = ["MultiTaskConditioner", "build_multitask_model", "task_inputs", "model_inputs",
           "make_multitask_policy", "init_multitask"]


class MultiTaskConditioner(nnx.Module):
    """``f_θ(u, T)`` of Fig. 1: pen MLP + character ResNet -> attention -> (..., N)."""

    def __init__(self, n: int, d: int = 64, heads: int = 4, depth: int = 2,
                 widths: tuple[int, ...] = (16, 32, 64), in_dim: int = 2, *, rngs: nnx.Rngs):
        self.pen = Mlp((in_dim, d, d), rngs=rngs)
        self.image = ResNet(1, widths, d, rngs=rngs)
        self.token_type = nnx.Param(0.02 * jax.random.normal(rngs.params(), (2, d)))  # (2, d)
        self.attention = AttentionStack(d, heads, depth, rngs=rngs)
        self.out = nnx.Linear(2 * d, n, rngs=rngs)

    def encode(self, images: jax.Array) -> jax.Array:
        """Character images (..., H, W, 1) -> task tokens (..., d)."""
        return self.image(images)

    def __call__(self, u: jax.Array, task: jax.Array) -> jax.Array:
        """u (..., in_dim), task tokens broadcastable to (..., d) -> learnt drive (..., N)."""
        pen = self.pen(u)  # (..., d)
        img = jnp.broadcast_to(task, pen.shape)  # (..., d)
        tokens = jnp.stack([pen, img], axis=-2) + self.token_type[...]  # (..., 2, d)
        tokens = self.attention(tokens)  # (..., 2, d)
        return self.out(tokens.reshape(*tokens.shape[:-2], -1))  # (..., N)


def build_multitask_model(cfg: MultiTaskConfig) -> nnx.Module:
    """The cell of ``cfg.run.model`` for ``len(cfg.shapes)`` tasks; fixed parts drawn from ``cfg.run.seed``."""
    n_tasks, run = len(cfg.shapes), cfg.run
    r = run.reservoir
    if run.model == "esn":
        res = build_reservoir(run.seed, r.n_nodes, r.connectivity, spectral_radius=r.spectral_radius, leak=r.leak,
                              input_scale=r.input_scale, in_dim=2 + n_tasks, weight_range=r.weight_range,
                              topology=r.topology, min_width=r.ell_width)
        return EchoStateLayer(res, ZeroEmbedding(r.n_nodes), LinearReadout(r.n_nodes, CHUNK, 2, rngs=nnx.Rngs(0)))
    rngs = nnx.Rngs(run.seed)
    embed = MultiTaskConditioner(r.n_nodes, cfg.d_model, cfg.heads, cfg.depth, cfg.widths, rngs=rngs)
    readout = ChunkReadout(r.n_nodes, run.hidden, CHUNK, 2, rngs=rngs)
    if run.model == "esl" and run.readout.kind == "linear+mlp":  # starts as the (task-blind) ESN of its reservoir
        readout = ResidualChunkReadout(r.n_nodes, run.hidden, CHUNK, 2, rngs=rngs)
        if cfg.zero_conditioner:
            embed.out.kernel[...] = jnp.zeros_like(embed.out.kernel[...])
            embed.out.bias[...] = jnp.zeros_like(embed.out.bias[...])
    if run.model in ("ff", "ff_ens"):
        return FeedForward(embed, readout)
    res = build_reservoir(run.seed, r.n_nodes, r.connectivity, spectral_radius=r.spectral_radius, leak=r.leak,
                          input_scale=r.input_scale, weight_range=r.weight_range, topology=r.topology,
                          min_width=r.ell_width)
    return EchoStateLayer(res, embed, readout)


def task_inputs(model_name: str, model: nnx.Module, images: jax.Array, first: int = 0) -> jax.Array:
    """The task input (S, 1, k) of ``images`` (S, H, H, 1): image tokens (k = d) or, for the
    ESN, one-hots of the shapes ``first .. first + S - 1`` of its task list (k = its ``W_in`` width - 2)."""
    if model_name == "esn":
        n_tasks = model.w_in[...].shape[1] - 2
        return jnp.eye(n_tasks, dtype=jnp.float32)[first : first + images.shape[0], None, :]
    return model.embed.encode(images)[:, None, :]


def model_inputs(model_name: str, u: jax.Array, task: jax.Array) -> tuple[jax.Array, Any]:
    """What the cell is called with: ``(u, task)``, or ``([u, one-hot], None)`` for the ESN."""
    if model_name == "esn":
        return jnp.concatenate([u, jnp.broadcast_to(task, (*u.shape[:-1], task.shape[-1]))], -1), None
    return u, task


def make_multitask_policy(cfg: MultiTaskConfig, graphdef: nnx.GraphDef) -> Policy:
    """The closed-loop :class:`Policy` of ``cfg.run.model``; ``params["task"]`` from :func:`task_inputs`.

    One object per (model, ensembling values, graphdef): the drawing functions compiled for a policy
    (:mod:`esl_mjx.multitask.evaluation`) are reused by every later call of the same run's model (a
    warm start scored, the λ and recipe selections, the final model) instead of compiling again."""
    return _policy(cfg.run.model, cfg.run.ens_period, cfg.run.ens_m, graphdef)


@functools.cache
def _policy(name: str, ens_period: int, ens_m: float, graphdef: nnx.GraphDef) -> Policy:
    def cell_init(params: Params, batch_shape):
        return nnx.merge(graphdef, params["trainable"], params["fixed"]).initialize_carry(tuple(batch_shape))

    def cell_step(params: Params, carry, position):
        model = nnx.merge(graphdef, params["trainable"], params["fixed"])
        u, task = model_inputs(name, normalise(position, params["norm"]), params["task"])
        carry, y = model(carry, u, task)
        return carry, denormalise(y, params["norm"])  # (..., 48, 2) dataset units

    if name != "ff_ens":
        return Policy(name, cell_init, cell_step, CHUNK)
    return with_temporal_ensembling(cell_init, cell_step, ens_period, ens_m)


def init_multitask(cfg: MultiTaskConfig) -> tuple[nnx.GraphDef, nnx.State, nnx.State]:
    """A fresh model of ``cfg`` split into (graphdef, trainable, fixed)."""
    return split_model(build_multitask_model(cfg))
