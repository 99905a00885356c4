"""Echo-state-property diagnostic: do two different initial states forget their difference?

The reservoir is driven twice by the same input sequence, from two different initial
states; the echo state property (App. A) holds on that input if ``|x_k - y_k| -> 0``.
:func:`contraction` returns the distance at every step; :func:`converges` checks that it
fell below ``tol`` (relative to the initial distance) by the end.

>>> from esl_mjx.models.reservoir import build_reservoir
>>> import jax.numpy as jnp
>>> res = build_reservoir(0, n=200, p=0.05, spectral_radius=0.2, leak=0.25)
>>> d = contraction(res, jnp.zeros((200, 2)), jnp.full(200, 0.9), jnp.full(200, -0.9))
>>> bool(d[-1] < 1e-6 * d[0])
True
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from esl_mjx.models.reservoir import Reservoir, leaky_step

__all__ = ["contraction", "converges"]


def contraction(res: Reservoir, inputs: jax.Array, x0: jax.Array, y0: jax.Array) -> jax.Array:
    """Distances |x_k - y_k| (T + 1,) of two trajectories driven by inputs (T, d_in)."""
    def step(c, u):
        x, y = c
        drive = res.w_in @ u
        x, y = leaky_step(res, x, drive), leaky_step(res, y, drive)
        return (x, y), jnp.linalg.norm(x - y)

    _, dist = jax.lax.scan(step, (x0, y0), inputs)
    return jnp.concatenate([jnp.linalg.norm(x0 - y0)[None], dist])


def converges(res: Reservoir, inputs: jax.Array, key: jax.Array, tol: float = 1e-3) -> bool:
    """Whether two random initial states in [-1, 1]^N merge to ``tol`` of their first distance."""
    k1, k2 = jax.random.split(key)
    n = res.w_in.shape[0]
    d = contraction(res, inputs, jax.random.uniform(k1, (n,), minval=-1, maxval=1),
                    jax.random.uniform(k2, (n,), minval=-1, maxval=1))
    return bool(d[-1] <= tol * d[0])
