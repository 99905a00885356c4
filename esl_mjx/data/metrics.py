"""Trajectory metrics of the paper, in JAX: discrete Fréchet, DTW, mean squared jerk.

Every function takes curves as ``(n, d)`` arrays (points × dimensions), is pure, and can be
``jax.jit``-ed and ``jax.vmap``-ed over a batch of equal-length curves. The two dynamic
programmes (Fréchet, DTW) sweep the cost grid along anti-diagonals: one ``lax.scan`` of
``n + m - 1`` steps, each a vector operation over a whole diagonal, instead of ``n · m``
scalar steps.

>>> import jax.numpy as jnp
>>> a = jnp.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
>>> b = jnp.array([[0.0, 1.0], [2.0, 1.0]])
>>> float(frechet(a, b)), float(dtw(a, b))
(1.4142135381698608, 3.4142136573791504)

References: T. Eiter, H. Mannila, "Computing discrete Fréchet distance", 1994 (the
recurrence); the paper's appendix B (DTW step pattern, boundary conditions, jerk).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.errors import InvalidCurveError

__all__ = ["frechet", "dtw", "dtw_velocity", "velocity", "mean_squared_jerk", "pointwise_distance"]


def _check_curve(x, name: str, min_points: int = 1) -> jax.Array:
    """Shape checks always; finiteness only on concrete (untraced) arrays."""
    if not isinstance(x, jax.core.Tracer):
        x = np.asarray(x)
        if x.dtype == object or not np.issubdtype(x.dtype, np.number):
            raise InvalidCurveError(f"{name} must be a numeric array, got dtype {x.dtype}")
    if x.ndim != 2:
        raise InvalidCurveError(f"{name} must be (points, dims), got shape {tuple(x.shape)}")
    if x.shape[0] < min_points or x.shape[1] < 1:
        raise InvalidCurveError(f"{name} needs at least {min_points} point(s) of ≥ 1 dim, got shape {tuple(x.shape)}")
    if not isinstance(x, jax.core.Tracer) and not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        raise InvalidCurveError(f"{name} has a non-finite value {x[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return jnp.asarray(x)


def _check_pair(a, b) -> tuple[jax.Array, jax.Array]:
    a, b = _check_curve(a, "a"), _check_curve(b, "b")
    if a.shape[1] != b.shape[1]:
        raise InvalidCurveError(f"curves differ in dimension: a {tuple(a.shape)} vs b {tuple(b.shape)}")
    dtype = jnp.result_type(a.dtype, b.dtype, jnp.float32)
    return a.astype(dtype), b.astype(dtype)


def pointwise_distance(p: jax.Array, q: jax.Array) -> jax.Array:
    """Euclidean distance over the last axis, with a finite gradient at zero distance."""
    sq = jnp.sum((p - q) ** 2, axis=-1)
    safe = jnp.where(sq > 0, sq, 1.0)
    return jnp.where(sq > 0, jnp.sqrt(safe), 0.0)


def _wavefront(a: jax.Array, b: jax.Array, combine: Callable, start_pad: float) -> jax.Array:
    """Fills ``C[i, j] = combine(dist(a_i, b_j), min(C[i-1, j], C[i, j-1], C[i-1, j-1]))``.

    ``C[0, 0] = dist(a_0, b_0)``; returns ``C[n-1, m-1]``. The carry holds the two previous
    anti-diagonals indexed by ``i`` (cell ``(i, k - i)`` on diagonal ``k``); cells off the
    grid hold ``+inf``. ``start_pad`` is the virtual ``C[-1, -1]`` that makes ``C[0, 0]``
    come out of the same formula (``-inf`` for max-combine, ``0`` for sum-combine).
    """
    n, m = a.shape[0], b.shape[0]
    inf = jnp.asarray(jnp.inf, a.dtype)
    i = jnp.arange(n)

    def diagonal(carry, k):
        prev, prev2 = carry  # (n,), (n,): diagonals k-1 and k-2
        j = k - i
        valid = (j >= 0) & (j < m)
        d = pointwise_distance(a, b[jnp.clip(j, 0, m - 1)])  # (n,)
        up = jnp.concatenate([jnp.full((1,), inf), prev[:-1]])  # C[i-1, j]
        left = prev  # C[i, j-1]
        corner = jnp.where(k == 0, jnp.asarray(start_pad, a.dtype), inf)
        diag = jnp.concatenate([corner[None], prev2[:-1]])  # C[i-1, j-1]
        best = jnp.minimum(jnp.minimum(up, left), diag)
        cur = jnp.where(valid, combine(d, best), inf)
        return (cur, prev), None

    init = (jnp.full((n,), inf), jnp.full((n,), inf))
    (last, _), _ = jax.lax.scan(diagonal, init, jnp.arange(n + m - 1))
    return last[n - 1]


def frechet(a: jax.Array, b: jax.Array) -> jax.Array:
    """Discrete Fréchet distance (Eiter–Mannila) between curves a (n, d) and b (m, d).

    Lengths may differ; a one-point curve is allowed.
    """
    a, b = _check_pair(a, b)
    return _wavefront(a, b, jnp.maximum, start_pad=-jnp.inf)


def dtw(a: jax.Array, b: jax.Array) -> jax.Array:
    """DTW distance: minimum over warping paths of the summed Euclidean point distances.

    The paper's admissible paths: boundary (0, 0) → (n-1, m-1), monotone, steps of
    (1, 0), (0, 1), (1, 1), each cell counted once (``symmetric1``, as ``similaritymeasures``).
    """
    a, b = _check_pair(a, b)
    return _wavefront(a, b, jnp.add, start_pad=0.0)


def velocity(x: jax.Array, dt: float) -> jax.Array:
    """Finite-difference velocity profile (n - 1, d) of a curve x (n, d) sampled every dt."""
    x = _check_curve(x, "x", min_points=2)
    return jnp.diff(x, axis=0) / dt


def dtw_velocity(a: jax.Array, b: jax.Array, dt: float) -> jax.Array:
    """DTW distance between the velocity profiles of a and b (the paper's Fig. 3g metric)."""
    return dtw(velocity(a, dt), velocity(b, dt))


def mean_squared_jerk(x: jax.Array, dt: float) -> jax.Array:
    """Mean over i of |j_i|², j_i = (x_{i+3} − 3x_{i+2} + 3x_{i+1} − x_i) / dt³ (paper, App. B).

    For d-dimensional curves |j_i|² is the squared Euclidean norm of the jerk vector, i.e.
    the paper's per-dimension quantity summed over dimensions. Needs at least 4 points.
    """
    x = _check_curve(x, "x", min_points=4)
    jerk = (x[3:] - 3.0 * x[2:-1] + 3.0 * x[1:-2] - x[:-3]) / dt**3  # (n - 3, d)
    return jnp.mean(jnp.sum(jerk**2, axis=-1))
