"""Soft dynamic time warping (Cuturi and Blondel, 2017) and its divergence (Blondel, Mensch and Vert, 2021).

A closed-loop drawing is scored by the discrete Fréchet distance, which ignores timing; a squared
error between the i-th drawn and the i-th demo point does not. Soft-DTW aligns the two paths first.
For paths x (n, d) and y (m, d), with δ_ij = ‖x_i - y_j‖², R_00 = 0 and R_i0 = R_0j = ∞,

    R_ij = δ_ij + min_γ(R_{i-1,j-1}, R_{i-1,j}, R_{i,j-1}),   min_γ(a) = -γ log Σ_k exp(-a_k / γ),

and ``soft_dtw(x, y) = R_nm``: a smooth minimum over every monotone alignment of the summed squared
distances (the DTW cost as γ → 0). It is not zero at x = y, so the loss is the divergence

    D_γ(x, y) = sdtw(x, y) - ½ sdtw(x, x) - ½ sdtw(y, y)  ≥ 0,  = 0 iff x = y,

(nonnegative because exp(-δ/γ) is a positive-definite kernel). R is filled one anti-diagonal
``i + j = k`` at a time under ``lax.scan``: n + m - 1 vector steps, differentiable by ``jax.grad``.

>>> import numpy as np
>>> x = jnp.asarray(np.c_[np.linspace(0, 1, 9), np.zeros(9)], jnp.float32)
>>> float(soft_dtw_divergence(x, x, 1e-3))
0.0
>>> y = jnp.concatenate([x[:1], x])  # the same path with its first point held one step longer
>>> bool(float(soft_dtw_divergence(x, y, 1e-3)) < 1e-3 < float(jnp.sum((x - y[:9]) ** 2)))
True
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["soft_dtw", "soft_dtw_divergence"]

_OFF = 1e10  # a cell outside the grid: finite, so exp(-_OFF / γ) underflows to 0 without inf - inf in a gradient


def _sq_dists(x: jax.Array, y: jax.Array) -> jax.Array:
    return jnp.sum((x[:, None, :] - y[None, :, :]) ** 2, axis=-1)


def soft_dtw(x: jax.Array, y: jax.Array, gamma: float) -> jax.Array:
    """``R_nm`` of the module docstring for x (n, d), y (m, d) and smoothing ``gamma`` > 0 (units of δ)."""
    n, m = x.shape[0], y.shape[0]
    cost = _sq_dists(x, y)
    rows = jnp.arange(n)

    def softmin(a, b, c):
        s = jnp.stack([a, b, c])
        lo = jnp.min(s, axis=0)
        return lo - gamma * jnp.log(jnp.sum(jnp.exp(-(s - lo) / gamma), axis=0))

    # diag[k][i + 1] = R(i, k - i) (0-based i, j); index 0 is the row i = -1 above the grid.
    def step(carry, k):
        two_back, one_back = carry
        cols = k - rows
        inside = (cols >= 0) & (cols < m)
        here = cost[rows, jnp.clip(cols, 0, m - 1)] + softmin(two_back[:-1], one_back[:-1], one_back[1:])
        diag = jnp.concatenate([jnp.full((1,), _OFF, x.dtype), jnp.where(inside, here, _OFF)])
        return (one_back, diag), None

    start = jnp.full((n + 1,), _OFF, x.dtype)
    (_, last), _ = jax.lax.scan(step, (start.at[0].set(0.0), start), jnp.arange(n + m - 1))
    return last[n]


def soft_dtw_divergence(x: jax.Array, y: jax.Array, gamma: float) -> jax.Array:
    """``D_γ(x, y)`` of the module docstring: zero at x = y, positive elsewhere."""
    return soft_dtw(x, y, gamma) - 0.5 * (soft_dtw(x, x, gamma) + soft_dtw(y, y, gamma))
