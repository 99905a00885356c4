"""Self-attention over the conditioner's tokens (paper, Fig. 1): pre-norm transformer blocks.

    x = x + MHA(LN(x))          # tokens (..., T, d) attend to each other (no mask)
    x = x + MLP(LN(x))          # d -> 4d -> d, GELU

The multi-task model has two tokens per time step (the pen embedding and the character
embedding), so attention is a tiny (2 × 2) mixing per head; blocks are plain NNX modules
around ``nnx.MultiHeadAttention`` (deterministic: no dropout).

>>> import jax.numpy as jnp
>>> from flax import nnx
>>> blocks = AttentionStack(d=16, heads=4, depth=2, rngs=nnx.Rngs(0))
>>> blocks(jnp.ones((5, 2, 16))).shape
(5, 2, 16)
"""

from __future__ import annotations

import jax
from flax import nnx

from esl_mjx.errors import InvalidConfigError

__all__ = ["AttentionBlock", "AttentionStack"]


class AttentionBlock(nnx.Module):
    """One pre-LayerNorm transformer block on tokens (..., T, d)."""

    def __init__(self, d: int, heads: int, mlp_ratio: int = 4, *, rngs: nnx.Rngs):
        if d < 1 or heads < 1 or d % heads:
            raise InvalidConfigError(f"attention width d={d!r} must be a positive multiple of heads={heads!r}")
        self.ln1 = nnx.LayerNorm(d, rngs=rngs)
        self.attn = nnx.MultiHeadAttention(num_heads=heads, in_features=d, decode=False,
                                           deterministic=True, rngs=rngs)
        self.ln2 = nnx.LayerNorm(d, rngs=rngs)
        self.fc1 = nnx.Linear(d, mlp_ratio * d, rngs=rngs)
        self.fc2 = nnx.Linear(mlp_ratio * d, d, rngs=rngs)

    def __call__(self, x: jax.Array) -> jax.Array:
        x = x + self.attn(self.ln1(x))
        return x + self.fc2(jax.nn.gelu(self.fc1(self.ln2(x))))


class AttentionStack(nnx.Module):
    """``depth`` :class:`AttentionBlock` s in sequence: (..., T, d) -> (..., T, d)."""

    def __init__(self, d: int, heads: int, depth: int, *, rngs: nnx.Rngs):
        if depth < 0:
            raise InvalidConfigError(f"attention depth must be >= 0, got {depth!r}")
        self.blocks = nnx.List([AttentionBlock(d, heads, rngs=rngs) for _ in range(depth)])

    def __call__(self, x: jax.Array) -> jax.Array:
        for block in self.blocks:
            x = block(x)
        return x
