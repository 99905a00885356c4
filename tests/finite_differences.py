"""The one finite-difference reference of the suite: central differences along directions.

``directional(f, x, v, eps)`` is (f(x + eps v) - f(x - eps v)) / (2 eps) for a scalar ``f`` of
a pytree ``x`` and a direction ``v`` of the same structure, which a test compares with
``jax.grad``'s ``<∇f(x), v>`` (:func:`grad_along`). The truncation error is O(eps² f'''), the
rounding error O(ulp(f) / eps): pick ``eps`` for the dtype (float64: ~1e-6, float32: ~1e-3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np

__all__ = ["directional", "along_axes", "grad_along"]


def _step(x: Any, v: Any, t: float) -> Any:
    return jax.tree.map(lambda a, b: a + t * b, x, v)


def directional(f: Callable[[Any], Any], x: Any, v: Any, eps: float) -> float:
    """Central difference of scalar ``f`` at pytree ``x`` along pytree ``v``."""
    return (float(f(_step(x, v, eps))) - float(f(_step(x, v, -eps)))) / (2 * eps)


def along_axes(f: Callable[[Any], Any], x: Any, eps: float) -> np.ndarray:
    """The finite-difference gradient of scalar ``f`` at a flat array ``x``, one axis at a time."""
    x = np.asarray(x)
    return np.array([directional(f, x, e.astype(x.dtype), eps) for e in np.eye(x.size).reshape(-1, *x.shape)])


def grad_along(grad: Any, v: Any) -> float:
    """``<grad, v>`` summed over the leaves of two pytrees of the same structure."""
    return float(sum(np.sum(np.asarray(g, np.float64) * np.asarray(b, np.float64))
                     for g, b in zip(jax.tree.leaves(grad), jax.tree.leaves(v))))
