"""ACT temporal ensembling (Zhao et al. 2023) over overlapping action chunks.

The policy is queried every ``period`` points; each query returns a chunk of ``C`` future
points. The point ``s`` steps ahead is the weighted mean of every stored chunk that covers
it, with weights ``exp(-m i)`` where ``i = 0`` is the *oldest* covering chunk. Coverage is
an explicit validity mask (a chunk exists and reaches that far), never ``actions != 0``.
With ``period = C`` there is no overlap and this is plain action chunking; ``period = 24``
with ``C = 48`` ensembles two chunks per point and doubles the queries (the paper's 2x latency).

>>> import jax.numpy as jnp
>>> st = init_state((), history=2, chunk=4, dim=1)
>>> st, out = update(st, jnp.full((4, 1), 1.0), period=2, m=0.0)
>>> out[:, 0].tolist()
[1.0, 1.0, 1.0, 1.0]
>>> st, out = update(st, jnp.full((4, 1), 3.0), period=2, m=0.0)
>>> out[:, 0].tolist()   # the first two points average chunk 1 (its tail) and chunk 2
[2.0, 2.0, 3.0, 3.0]
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from esl_mjx.errors import InvalidConfigError

__all__ = ["EnsembleState", "history_length", "init_state", "weights", "update"]


class EnsembleState(NamedTuple):
    """The last ``H`` chunks, newest first, and which of them exist."""

    chunks: jax.Array  # (..., H, C, d): chunks[h] was predicted h queries ago
    valid: jax.Array  # (..., H) bool


def history_length(chunk: int, period: int) -> int:
    """How many past chunks can still cover a point: ``ceil(C / period)``."""
    if not 1 <= period <= chunk:
        raise InvalidConfigError(f"query period must be in [1, {chunk}], got {period!r}")
    return math.ceil(chunk / period)


def init_state(batch_shape: tuple[int, ...], history: int, chunk: int, dim: int) -> EnsembleState:
    """No chunk yet: all invalid."""
    return EnsembleState(jnp.zeros((*batch_shape, history, chunk, dim), jnp.float32),
                         jnp.zeros((*batch_shape, history), bool))


def weights(valid: jax.Array, period: int, m: float, chunk: int) -> jax.Array:
    """Normalised weights (..., H, C): chunk h's share of the point s ahead of the newest query.

    Chunk ``h`` covers that point (at its own index ``h * period + s``) if it is valid and
    ``h * period + s < C``; ``i`` counts the covering chunks older than ``h``.
    """
    h = jnp.arange(valid.shape[-1])[:, None]  # (H, 1)
    s = jnp.arange(chunk)[None, :]  # (1, C)
    covers = valid[..., :, None] & (h * period + s < chunk)  # (..., H, C)
    older = jnp.flip(jnp.cumsum(jnp.flip(covers, -2), axis=-2), -2) - covers  # i: 0 for the oldest
    w = jnp.where(covers, jnp.exp(-m * older), 0.0)
    return w / jnp.sum(w, axis=-2, keepdims=True)


def update(state: EnsembleState, new_chunk: jax.Array, period: int, m: float) -> tuple[EnsembleState, jax.Array]:
    """Stores ``new_chunk`` (..., C, d) and returns the ensembled next ``C`` points (..., C, d).

    Only the first ``period`` points are executed before the next query.
    """
    chunks = jnp.concatenate([new_chunk[..., None, :, :], state.chunks[..., :-1, :, :]], axis=-3)
    valid = jnp.concatenate([jnp.ones_like(state.valid[..., :1]), state.valid[..., :-1]], axis=-1)
    c = new_chunk.shape[-2]
    # Align: chunk h's entry for point s is at its index h * period + s (clipped where invalid).
    h = jnp.arange(chunks.shape[-3])[:, None]
    idx = jnp.minimum(h * period + jnp.arange(c)[None, :], c - 1)  # (H, C)
    aligned = jnp.take_along_axis(chunks, jnp.broadcast_to(idx[..., None], chunks.shape), axis=-2)
    w = weights(valid, period, m, c)  # (..., H, C)
    out = jnp.sum(w[..., None] * aligned, axis=-3)  # (..., C, d)
    return EnsembleState(chunks, valid), out
