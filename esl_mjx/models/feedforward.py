"""The FF baseline (paper, Sec. 5.2.2): the ESL's learnable layers with the reservoir removed.

``y = g_θ(tanh(f_θ(u)))`` with the same ``f_θ`` (position -> N) and ``g_θ`` (N -> chunk)
as :mod:`esl_mjx.models.esl`, so the learnable parameter count is exactly the ESL's. It keeps the
recurrent-cell contract with an empty carry (..., 0), so every model rolls out the same way.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.models.esl import ChunkReadout, InputEmbedding

__all__ = ["FeedForward", "build_feedforward"]


class FeedForward(nnx.Module):
    """Action chunking without memory: chunk (..., chunk, d) from the current position only."""

    def __init__(self, embed: nnx.Module, readout: nnx.Module):
        self.embed, self.readout = embed, readout

    def initialize_carry(self, batch_shape: tuple[int, ...] = ()) -> jax.Array:
        return jnp.zeros((*batch_shape, 0), jnp.float32)  # (*B, 0): no state

    def __call__(self, carry: jax.Array, u: jax.Array, task=None) -> tuple[jax.Array, jax.Array]:
        return carry, self.readout(jnp.tanh(self.embed(u, task)))


def build_feedforward(n: int, hidden: int, chunk: int = 48, dim: int = 2, *, seed: int = 0) -> FeedForward:
    """FF with the ESL's layer sizes: f_θ (dim -> hidden -> n), g_θ (n -> hidden -> chunk*dim)."""
    rngs = nnx.Rngs(seed)
    return FeedForward(InputEmbedding(dim, hidden, n, rngs=rngs), ChunkReadout(n, hidden, chunk, dim, rngs=rngs))
