"""The image branch of the multi-task conditioner (paper, Fig. 1): a small ResNet.

    image (..., H, W, C) ─ stem conv 3×3 ─┬─ stage 1: residual block, stride 2 ─┐
                                          └─ ... one block per width ───────────┴─ GroupNorm, ReLU
                                             ─ global mean pool ─ Linear ─ embedding (..., d)

Each residual block is ``relu(skip(x) + conv(relu(norm(conv(relu(norm(x)))))))`` with a
strided 1×1 projection as ``skip`` when the width or resolution changes. Normalisation is
GroupNorm: no running statistics, so the model is a pure function of its parameters and
an image gives the same embedding in training and evaluation.

>>> import jax.numpy as jnp
>>> from flax import nnx
>>> net = ResNet(in_channels=1, widths=(8, 16), embed_dim=32, rngs=nnx.Rngs(0))
>>> net(jnp.zeros((3, 32, 32, 1))).shape
(3, 32)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.errors import InvalidConfigError

__all__ = ["ResidualBlock", "ResNet"]


def _groups(width: int, groups: int) -> int:
    """The largest divisor of ``width`` not above ``groups`` (GroupNorm needs one)."""
    return max(g for g in range(1, min(groups, width) + 1) if width % g == 0)


class ResidualBlock(nnx.Module):
    """Pre-activation residual block: (..., H, W, c_in) -> (..., H/s, W/s, c_out)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, groups: int = 8, *, rngs: nnx.Rngs):
        self.norm1 = nnx.GroupNorm(c_in, num_groups=_groups(c_in, groups), rngs=rngs)
        self.conv1 = nnx.Conv(c_in, c_out, (3, 3), strides=stride, rngs=rngs)
        self.norm2 = nnx.GroupNorm(c_out, num_groups=_groups(c_out, groups), rngs=rngs)
        self.conv2 = nnx.Conv(c_out, c_out, (3, 3), rngs=rngs)
        needs_proj = stride != 1 or c_in != c_out
        self.skip = nnx.Conv(c_in, c_out, (1, 1), strides=stride, rngs=rngs) if needs_proj else None

    def __call__(self, x: jax.Array) -> jax.Array:
        h = self.conv1(jax.nn.relu(self.norm1(x)))
        h = self.conv2(jax.nn.relu(self.norm2(h)))
        return (x if self.skip is None else self.skip(x)) + h


class ResNet(nnx.Module):
    """Image (..., H, W, C) -> embedding (..., embed_dim); one stride-2 block per width."""

    def __init__(self, in_channels: int = 1, widths: tuple[int, ...] = (16, 32, 64), embed_dim: int = 64,
                 groups: int = 8, *, rngs: nnx.Rngs):
        if not widths or any(w < 1 for w in widths) or embed_dim < 1 or in_channels < 1:
            raise InvalidConfigError(f"ResNet needs positive sizes: in_channels={in_channels!r}, "
                                     f"widths={widths!r}, embed_dim={embed_dim!r}")
        self.stem = nnx.Conv(in_channels, widths[0], (3, 3), rngs=rngs)
        self.blocks = nnx.List([ResidualBlock(a, b, stride=2, groups=groups, rngs=rngs)
                                for a, b in zip((widths[0], *widths[:-1]), widths)])
        self.norm = nnx.GroupNorm(widths[-1], num_groups=_groups(widths[-1], groups), rngs=rngs)
        self.head = nnx.Linear(widths[-1], embed_dim, rngs=rngs)

    def __call__(self, images: jax.Array) -> jax.Array:
        x = self.stem(images)  # (..., H, W, w0)
        for block in self.blocks:
            x = block(x)  # halves H and W
        x = jax.nn.relu(self.norm(x))
        return self.head(jnp.mean(x, axis=(-3, -2)))  # global mean pool -> (..., embed_dim)
