"""Closed-loop drawing: the policy is fed its own previous prediction, never the demo.

From the start point ``p_0`` the policy returns a chunk; its first ``stride`` points are
drawn and the last drawn point is the next input (plus optional Gaussian noise of std
``noise_scale`` dataset units, drawn afresh at every query, on the *fed-back* position only).
The drawing is complete when it has at least as many points as the demo (1000):
``n_queries = ceil((T - 1) / stride)`` queries, ``1 + n_queries * stride`` points
(21 queries and 1009 points for chunks of 48). The whole drawing is one ``lax.scan``.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.policy import Params, Policy

__all__ = ["n_queries", "rollout", "make_rollout"]


def n_queries(demo_len: int, stride: int) -> int:
    """Queries needed to draw at least ``demo_len`` points including the start point."""
    if demo_len < 2 or stride < 1:
        raise InvalidConfigError(f"need demo_len >= 2 and stride >= 1, got {demo_len}, {stride}")
    return math.ceil((demo_len - 1) / stride)


def rollout(policy: Policy, params: Params, start: jax.Array, queries: int,
            key: jax.Array | None = None, noise_scale: jax.Array | float = 0.0, unroll: int | bool = 1,
            offsets: jax.Array | None = None) -> jax.Array:
    """Draws from ``start`` (..., 2): returns (..., 1 + queries * stride, 2) in dataset units.

    ``unroll`` is ``lax.scan``'s: ``True`` compiles the queries as straight-line code (no loop),
    which a GPU can launch as one CUDA graph (docs/benchmarks.md, latency). ``offsets``
    (queries, ..., 2): added to the position fed into each query, after the noise (the pen moved
    by a push, :mod:`esl_mjx.learn.push`); ``None`` adds nothing.
    """
    batch = start.shape[:-1]
    keys = jax.random.split(key, queries) if key is not None else None  # None: no noise at all

    def step(c, x):
        (carry, pos), (k, off) = c, x
        fed = pos if k is None else pos + noise_scale * jax.random.normal(k, pos.shape, pos.dtype)
        fed = fed if off is None else fed + off
        carry, chunk = policy.policy_step(params, carry, fed)
        drawn = chunk[..., : policy.stride, :]  # (..., stride, 2)
        return (carry, drawn[..., -1, :]), drawn

    _, drawn = jax.lax.scan(step, (policy.init_carry(params, batch), start), (keys, offsets), length=queries,
                               unroll=unroll)  # (Q, ..., stride, 2)
    drawn = jnp.moveaxis(drawn, 0, -3).reshape(*batch, queries * policy.stride, start.shape[-1])
    return jnp.concatenate([start[..., None, :], drawn], axis=-2)


def make_rollout(policy: Policy, queries: int, noisy: bool = True, unroll: int | bool = 1) -> Callable:
    """Jitted ``(params, start, key, noise_scale) -> drawing`` (``noisy=False``: ``(params, start)``).

    One jitted function per (policy, queries, noisy, unroll, reservoir matvec backend), so a caller that
    draws one policy many times with other parameters (the inner-fold λ selection: 30 drawings a run)
    traces it once, not once a call; the backend is in the key because it is read while tracing.
    """
    from esl_mjx.models.reservoir import matvec_backend

    return _jitted_rollout(policy, queries, noisy, unroll, matvec_backend())


@functools.lru_cache(maxsize=64)
def _jitted_rollout(policy: Policy, queries: int, noisy: bool, unroll: int | bool, backend: str) -> Callable:
    if not noisy:
        return jax.jit(lambda params, start: rollout(policy, params, start, queries, unroll=unroll))
    return jax.jit(lambda params, start, key, noise_scale: rollout(policy, params, start, queries, key, noise_scale,
                                                                   unroll))
