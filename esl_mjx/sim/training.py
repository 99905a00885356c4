"""End-to-end gradients through the simulator: MJX physics, the JAX IK and the reservoir.

The loss of one arm is the time-aligned squared error of its pen trace against the
demonstration it started from, in model units (dataset units / the normaliser's scale)::

    L_arm = mean_{t < P} | (pen_t - demo_t) / scale |^2          # P = drawn points compared

(no soft-DTW/Fréchet-aligned term: the kinematic model already follows the demo's
timing, and the trace is compared point for point). Reverse mode runs through the whole
drawing (BPTT over every policy query and control step) w.r.t. ``params["trainable"]``
only; the fixed reservoir, ``W_in``, leak, normaliser and MJX model are arguments that
receive no gradient. ``remat=True`` wraps each policy query in ``jax.checkpoint``.

Why MJX is reverse-differentiable here (docs/environment.md, pitfall 3; set by
``robots.build_spec`` and ``WriterConfig(contacts=False)``): contacts and joint-limit
constraints are disabled, so the constraint solver has no rows and no ``while_loop``;
``opt.iterations = 1`` (``ls_iterations = 4``) bounds it anyway; the integrator is
``implicitfast``; substeps and IK iterations are ``lax.scan`` of fixed length.

NaN safety: gradients are taken *per arm* (``vmap(value_and_grad)``), and an arm that
diverged (non-finite pen/qpos/loss/gradient, or a non-finite waypoint) is dropped with
``jnp.where`` before the batch reduction, so its loss and gradient are exactly zero and
NaNs never reach the sum. The count is reported. An arm that only left the board or the
IK's reach (the writer's ``unreachable`` flag) has a finite trace and stays in the loss
(counted as ``unreachable_arms``): masking it lets the loss fall by shedding hard arms instead
of by drawing better (measured: docs/results/sim.md).

The train state is the one of every pipeline, :class:`esl_mjx.learn.training.TrainState`
(:func:`esl_mjx.learn.training.init_train_state` with ``stream=NOISE_STREAM``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from esl_mjx.errors import InvalidConfigError
from esl_mjx.data.windows import Normaliser
from esl_mjx.learn.training import TrainState
from esl_mjx.models.policy import Policy
from esl_mjx.sim.closed_loop import burn_in, closed_loop

__all__ = ["NOISE_STREAM", "SimBatch", "SimSetup", "make_batch", "trace_loss", "arm_loss", "loss_fn", "batch_loss",
           "train_step"]

NOISE_STREAM = 6  # init_train_state(cfg, trainable, tx, stream=NOISE_STREAM): the arms' noise keys


@struct.dataclass
class SimBatch:
    """A flat batch of arms (shard it along axis 0)."""

    key: jax.Array  # (B, 2) uint32 PRNG key data, one per arm (joint noise)
    start: jax.Array  # (B, 2) LASA start point of each arm's segment
    demo: jax.Array  # (B, P, 2) the demo segment each arm is scored against (from its start point)
    burn_in: jax.Array  # (B, Qb, 2) demo points fed to the policy before the segment (Qb may be 0)
    n_burn: jax.Array  # (B,) int32 queries of burn_in used (the segment starts at demo point n_burn * stride)


class SimSetup(NamedTuple):
    """Static half of a train step (hashable: pass it as a static argument of ``jit``)."""

    policy: Policy
    writer: Any  # a Writer (or any object with its pure reset/step)
    tx: optax.GradientTransformation
    queries: int  # policy queries per drawing
    remat: bool = True  # jax.checkpoint per policy query


def make_batch(demos: np.ndarray, batch: int, points: int, key: jax.Array, segment_stride: int | None = None) -> SimBatch:
    """Arm ``i`` draws demo ``i % D`` with its own noise key; demos (D, T, 2) -> a :class:`SimBatch`.

    ``segment_stride=None``: every arm draws the first ``points`` points of its demo. An integer
    (the policy's stride): each arm draws a random ``points``-long segment starting at a multiple of
    it (``k * stride``, uniform over those that fit), and the policy is first fed the demo's points
    ``0, stride, ..., (k - 1) * stride`` (:func:`esl_mjx.sim.closed_loop.burn_in`), so its reservoir enters
    the segment as the demo's beginning leaves it: truncated BPTT over the whole drawing.
    """
    demos = np.asarray(demos, np.float32)
    if demos.ndim != 3 or demos.shape[-1] != 2 or not 2 <= points <= demos.shape[1]:
        raise InvalidConfigError(f"need demos (D, T, 2) with 2 <= points <= T, got {demos.shape}, points={points!r}")
    if batch < 1:
        raise InvalidConfigError(f"batch must be >= 1, got {batch!r}")
    if segment_stride is not None and (not isinstance(segment_stride, int) or segment_stride < 1):
        raise InvalidConfigError(f"segment_stride must be a positive integer or None, got {segment_stride!r}")
    idx = np.arange(batch) % demos.shape[0]
    keys = jax.random.key_data(jax.random.split(key, batch))
    if segment_stride is None:
        return SimBatch(key=keys, start=jnp.asarray(demos[idx, 0]), demo=jnp.asarray(demos[idx, :points]),
                        burn_in=jnp.zeros((batch, 0, 2), jnp.float32), n_burn=jnp.zeros(batch, jnp.int32))
    last = (demos.shape[1] - points) // segment_stride  # the latest segment start, in queries
    n = np.asarray(jax.random.randint(jax.random.fold_in(key, 1), (batch,), 0, last + 1))  # (B,)
    off = n * segment_stride
    seg = np.stack([demos[i, o:o + points] for i, o in zip(idx, off)])  # (B, P, 2)
    burn = demos[idx][:, : last * segment_stride : segment_stride]  # (B, last, 2)
    return SimBatch(key=keys, start=jnp.asarray(seg[:, 0]), demo=jnp.asarray(seg), burn_in=jnp.asarray(burn),
                    n_burn=jnp.asarray(n, jnp.int32))


def trace_loss(pen: jax.Array, demo: jax.Array, norm: Normaliser) -> jax.Array:
    """Time-aligned mean squared error, model units: pen (>= P, 2) vs demo (P, 2) -> ()."""
    err = (pen[: demo.shape[0]] - demo) / norm.scale  # (P, 2)
    return jnp.mean(jnp.sum(err**2, axis=-1))


def arm_loss(trainable, params, wparams, key, start, demo, setup: SimSetup, burn=None, n_burn=None):
    """Loss of one arm and ``(drawn, unreachable)`` (() bools; see :class:`SimTrace`).

    ``burn`` (Qb, 2) and ``n_burn`` (): the policy's burn-in before the segment (none if Qb = 0).
    """
    p = {**params, "trainable": trainable}
    carry = burn_in(setup.policy, p, burn, n_burn) if burn is not None and burn.shape[0] else None
    tr = closed_loop(setup.policy, setup.writer, p, wparams, jax.random.wrap_key_data(key), start,
                     setup.queries, setup.remat, carry)
    loss = trace_loss(tr.pen, demo, params["norm"])
    return loss, (tr.drawn & jnp.isfinite(loss), tr.unreachable)


_ARM_AXES = (None, None, None, 0, 0, 0, None, 0, 0)  # arm_loss's arguments: batched over arms or shared


def _masked_mean(losses, valid, unreachable):
    """Batch loss over the valid arms and its counts: ``(loss, denom, metrics)``."""
    n_valid = jnp.sum(valid)
    denom = jnp.maximum(n_valid, 1).astype(losses.dtype)
    loss = jnp.sum(jnp.where(valid, losses, 0.0)) / denom
    return loss, denom, dict(loss=loss, valid_arms=n_valid, diverged_arms=valid.shape[0] - n_valid,
                             unreachable_arms=jnp.sum(valid & unreachable))


def loss_fn(trainable, params, wparams, batch: SimBatch, setup: SimSetup):
    """Masked batch loss and gradient: ``(loss, grads, metrics)``; diverged arms contribute exactly 0.

    ``params`` holds ``"fixed"`` and ``"norm"`` (its ``"trainable"`` entry is ignored).
    """
    per_arm = jax.vmap(jax.value_and_grad(arm_loss, has_aux=True), in_axes=_ARM_AXES)
    (losses, (drawn, unreachable)), grads = per_arm(trainable, params, wparams, batch.key, batch.start, batch.demo,
                                                    setup, batch.burn_in, batch.n_burn)
    grad_finite = jnp.stack([jnp.all(jnp.isfinite(g.reshape(g.shape[0], -1)), axis=1)
                             for g in jax.tree.leaves(grads)]).all(0)  # (B,)
    valid = drawn & grad_finite
    loss, denom, metrics = _masked_mean(losses, valid, unreachable)

    def reduce(g):  # (B, ...) -> (...), masked before the sum
        mask = valid.reshape(valid.shape + (1,) * (g.ndim - 1))
        return jnp.sum(jnp.where(mask, g, 0.0), axis=0) / denom.astype(g.dtype)

    grads = jax.tree.map(reduce, grads)
    return loss, grads, {**metrics, "grad_norm": optax.global_norm(grads)}


def batch_loss(trainable, params, wparams, batch: SimBatch, setup: SimSetup):
    """Masked batch loss without gradients: ``(loss, metrics)``, the forward half of :func:`loss_fn`
    (what a fixed validation batch is scored with)."""
    losses, (drawn, unreachable) = jax.vmap(arm_loss, in_axes=_ARM_AXES)(
        trainable, params, wparams, batch.key, batch.start, batch.demo, setup, batch.burn_in, batch.n_burn)
    loss, _, metrics = _masked_mean(losses, drawn, unreachable)
    return loss, metrics


def train_step(state: TrainState, params, wparams, batch: SimBatch, setup: SimSetup):
    """One AdamW step on the masked end-to-end loss: ``(state, metrics)``. Jit it outside
    (``static_argnames="setup"``); ``batch`` may be sharded over devices."""
    _, grads, metrics = loss_fn(state.trainable, params, wparams, batch, setup)
    updates, opt_state = setup.tx.update(grads, state.opt_state, state.trainable)
    trainable = optax.apply_updates(state.trainable, updates)
    return state._replace(step=state.step + 1, trainable=trainable, opt_state=opt_state), metrics
