"""The Echo State Layer (paper, Sec. 4.1): a fixed leaky reservoir driven by ``W_in u + f_θ(u, T)``.

A recurrent cell with the Flax contract ``(carry, x) -> (carry, y)`` and
``initialize_carry(batch_shape)``, so it drops into ``lax.scan`` / ``nnx.RNN``:

    I(t) = W_in u(t) + f_θ(u(t), T)
    x(t) = (1 - α) x(t-1) + α tanh(I(t) + W x(t-1))
    y(t) = g_θ(x(t))                      # an action chunk (chunk, d)

The reservoir ``W`` (sparse ELL), ``W_in`` and ``α`` are :class:`Fixed` variables, not
``nnx.Param``: ``nnx.split(layer, nnx.Param, Fixed)`` separates what the optimiser sees
from what it must not. ``f_θ`` and ``g_θ`` are injectable modules: any ``embed(u, task)``
returning (..., N) (e.g. an image + attention conditioner) and any ``readout(x)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.models.reservoir import Ell, Reservoir, input_drive, leaky_step

__all__ = ["Fixed", "Mlp", "InputEmbedding", "ChunkReadout", "ResidualChunkReadout", "EchoStateLayer",
           "fixed_reservoir", "FULL", "ridge_linear"]

# Products whose operands come out of a ridge fit run at full float32 precision: a GPU's default
# (TF32, 10-bit mantissa) perturbs a λ-1e-8 readout's output by its condition number
# (docs/environment.md, "TF32").
FULL = jax.lax.Precision.HIGHEST


def ridge_linear(n: int, out: int, *, rngs: nnx.Rngs) -> nnx.Linear:
    """The zero-initialised ``n -> out`` linear map a ridge regression fits, at :data:`FULL` precision."""
    return nnx.Linear(n, out, kernel_init=nnx.initializers.zeros, precision=FULL, rngs=rngs)


class Fixed(nnx.Variable):
    """A non-trainable array (reservoir, ``W_in``, leak): never handed to the optimiser."""


class Mlp(nnx.Module):
    """Linear layers with ``tanh`` between them: sizes ``(d_0, ..., d_L)``.

    ``zero_last=True`` zero-initialises the last layer (kernel and bias), so the fresh MLP
    outputs exactly 0 (a residual branch that starts switched off).
    """

    def __init__(self, sizes: tuple[int, ...], *, rngs: nnx.Rngs, zero_last: bool = False):
        zeros = nnx.initializers.zeros
        n = len(sizes) - 1
        self.layers = nnx.List([
            nnx.Linear(a, b, rngs=rngs, **(dict(kernel_init=zeros) if zero_last and i == n - 1 else {}))
            for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:]))])

    def __call__(self, x: jax.Array) -> jax.Array:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = jnp.tanh(x)
        return x


class InputEmbedding(nnx.Module):
    """The single-task ``f_θ(u, T)``: an MLP of the position; ``task`` is ignored."""

    def __init__(self, in_dim: int, hidden: int, n: int, *, rngs: nnx.Rngs, zero_last: bool = False):
        self.mlp = Mlp((in_dim, hidden, n), rngs=rngs, zero_last=zero_last)

    def __call__(self, u: jax.Array, task=None) -> jax.Array:  # (..., d) -> (..., N)
        return self.mlp(u)


class ChunkReadout(nnx.Module):
    """``g_θ``: state (..., N) -> chunk (..., chunk, d) through one hidden layer."""

    def __init__(self, n: int, hidden: int, chunk: int, out_dim: int, *, rngs: nnx.Rngs):
        self.mlp = Mlp((n, hidden, chunk * out_dim), rngs=rngs)
        self.chunk, self.out_dim = chunk, out_dim

    def __call__(self, x: jax.Array) -> jax.Array:
        return self.mlp(x).reshape(*x.shape[:-1], self.chunk, self.out_dim)


class ResidualChunkReadout(nnx.Module):
    """``g_θ(x) = W_lin x + b + MLP(x)``: a linear path from the full state plus an MLP branch.

    Both start at exactly 0 (``W_lin``, ``b`` zero; the MLP's last layer zero), so with
    :func:`esl_mjx.models.esn.fit_readout` (which fits ``self.linear``) the fresh layer *is* the
    ESN of its reservoir; BPTT then fine-tunes everything (docs/results/esl_recipe.md, warm start).
    """

    def __init__(self, n: int, hidden: int, chunk: int, out_dim: int, *, rngs: nnx.Rngs):
        self.linear = ridge_linear(n, chunk * out_dim, rngs=rngs)
        self.mlp = Mlp((n, hidden, chunk * out_dim), rngs=rngs, zero_last=True)
        self.chunk, self.out_dim = chunk, out_dim

    def __call__(self, x: jax.Array) -> jax.Array:
        return (self.linear(x) + self.mlp(x)).reshape(*x.shape[:-1], self.chunk, self.out_dim)


def fixed_reservoir(res: Reservoir) -> dict[str, Fixed]:
    """The reservoir arrays wrapped as :class:`Fixed` variables (one per array)."""
    return dict(indices=Fixed(res.w.indices), values=Fixed(res.w.values), t_indices=Fixed(res.w.t_indices),
                t_values=Fixed(res.w.t_values), w_in=Fixed(res.w_in), leak=Fixed(res.leak))


class EchoStateLayer(nnx.Module):
    """The paper's layer: fixed reservoir + learnable ``embed`` (f_θ) and ``readout`` (g_θ)."""

    def __init__(self, reservoir: Reservoir, embed: nnx.Module, readout: nnx.Module):
        for name, var in fixed_reservoir(reservoir).items():
            setattr(self, name, var)
        self.embed, self.readout = embed, readout

    @property
    def n(self) -> int:
        return self.w_in.shape[0]

    def reservoir(self) -> Reservoir:
        """The fixed arrays as a :class:`Reservoir` pytree."""
        w = Ell(self.indices[...], self.values[...], self.t_indices[...], self.t_values[...])
        return Reservoir(w, self.w_in[...], self.leak[...])

    def initialize_carry(self, batch_shape: tuple[int, ...] = ()) -> jax.Array:
        """The paper's initial state: zeros (*batch_shape, N)."""
        return jnp.zeros((*batch_shape, self.n), self.w_in.dtype)

    def __call__(self, carry: jax.Array, u: jax.Array, task=None) -> tuple[jax.Array, jax.Array]:
        """carry (..., N), u (..., d) -> (new carry (..., N), y = g_θ(new carry))."""
        res = self.reservoir()
        drive = input_drive(res, u) + self.embed(u, task)  # (..., N)
        x = leaky_step(res, carry, drive)
        return x, self.readout(x)
