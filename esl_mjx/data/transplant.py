"""Start transplants: every demo's shape moved onto every other demo's start, the move fading out
toward the goal.

LASA demos of one shape start apart and meet at a common goal. A held-out demo starts somewhere
else again; the no-model predictor "the mean demo moved onto the start, the shift fading out"
(``shifted_mean`` of :mod:`esl_mjx.report.heldout_floor`; docs/results/heldout.md compares it with the
models) is that prior. The transplants make it training data, from the training demos alone: for
demos ``d_i`` with starts ``s_i = d_i(0)``, ``T`` points and ``τ = t / (T − 1)``,

    d_{i→j}(t) = d_i(t) + (1 − τ) (s_j − s_i),      i ≠ j,

which starts at ``s_j``, ends where ``d_i`` ends, and keeps ``d_i``'s velocities up to the constant
``(s_i − s_j) / (T − 1)``. Only the demos passed in are used, so a held-out or inner fold that drops a
demo drops its start too. The map commutes with any per-axis affine normalisation
``x ↦ (x − μ) / σ`` (the shift is a difference of points), so it can run on normalised demos.

>>> import numpy as np
>>> pos = np.array([[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], [[4.0, 0.0], [3.0, 1.0], [2.0, 2.0]]])
>>> out = transplant_starts(pos)
>>> out.shape
(4, 3, 2)
>>> out[2].tolist()  # demo 0 moved onto demo 1's start: starts at (4, 0), ends at demo 0's end
[[4.0, 0.0], [3.0, 1.0], [2.0, 2.0]]
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["move_start", "transplant_starts"]


def move_start(demo, start):
    """``demo`` (T, d) moved onto ``start`` (d,), the shift fading out toward its end:
    ``demo(t) + (1 − τ)(start − demo(0))``; NumPy or JAX, as ``demo``.

    >>> move_start(np.array([[0.0], [1.0], [2.0]]), np.array([2.0])).ravel().tolist()
    [2.0, 2.0, 2.0]
    """
    xp = np if isinstance(demo, np.ndarray) else jnp
    fade = (1.0 - xp.linspace(0.0, 1.0, demo.shape[0], dtype=demo.dtype))[:, None]
    return demo + fade * (start - demo[0])


def transplant_starts(pos):
    """The demos ``pos`` (D, T, d) followed by their D (D − 1) transplants ``d_{i→j}``, i-major
    (``i = 0, j = 1, 2, …``): (D², T, d), same array type (NumPy or JAX) as ``pos``."""
    xp = np if isinstance(pos, np.ndarray) else jnp
    n = pos.shape[0]
    moved = [move_start(pos[i], pos[j, 0]) for i in range(n) for j in range(n) if j != i]
    return xp.concatenate([pos, xp.stack(moved)]) if moved else pos
