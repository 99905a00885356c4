"""Variable projection: f_θ trained by BPTT through closed-loop drawings of demos the readout never saw.

``RunConfig.bptt.objective="inner_folds"``. g_θ's linear path is not a parameter of the gradient step
but the ridge solution for the current f_θ (Golub and Pereyra's variable projection). For each
training demo j, let ``X_{-j}(θ)`` hold the teacher-forced states of the other training demos'
windows and of their noisy copies, a bias column appended, and ``Y_{-j}`` their chunks; in the
dual form (fewer windows S than states N)

    W_{-j}(θ) = X_{-j}ᵀ (X_{-j} X_{-j}ᵀ + λ I)⁻¹ Y_{-j}.

Demo j is then drawn closed loop from its start with ``W_{-j}``: ``x_i = (1-α) x_{i-1} + α tanh(W_in u_i
+ f_θ(u_i) + W x_{i-1})``, chunk ``c_i = [x_i, 1] W_{-j}``, ``u_{i+1} = c_i[-1] + ε_i``, and

    L(θ) = (1/D) Σ_j mean_{i,k} ‖c_{i,k} - y_{j,i,k}‖²,

or, with ``loss="soft_dtw"``, the soft-DTW divergence of the drawn path (every chunk's points in order)
and demo j's, per drawn point: ``(1/D) Σ_j D_γ(c_j, y_j) / (W K)`` (:mod:`esl_mjx.learn.soft_dtw`),
which, like the Fréchet distance the drawings are scored by, does not charge a drawing for its timing;
whose gradient flows through the drawing, the solve and the states into θ. Every term scores a
demo its readout was not fitted on, so descending L is learning to generalise across demos, not
to interpolate them; and the linear path stays at its optimum, which Adam's coherent ~lr steps
on a 5000-wide fan-in cannot hold (:mod:`esl_mjx.learn.training`). Only f_θ moves; the pipeline
refits the linear path on every training demo (:func:`esl_mjx.learn.pipeline.fit_esn_readout`,
same λ and noisy copies) before each checkpoint, so a saved model is the readout of its drive.

>>> import numpy as np
>>> x = np.random.default_rng(0).normal(size=(6, 9)); y = np.random.default_rng(1).normal(size=(6, 2))
>>> w, b = dual_ridge(jnp.asarray(x), jnp.asarray(y), 0.5)
>>> from esl_mjx.models.esn import ridge
>>> w64, b64 = ridge(x, y, 0.5)
>>> bool(np.allclose(w, w64, atol=1e-5) and np.allclose(b, b64, atol=1e-5))
True
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import INNER_LOSSES, NOISE_COPIES
from esl_mjx.learn.soft_dtw import soft_dtw_divergence
from esl_mjx.models.reservoir import input_drive, leaky_step

__all__ = ["dual_ridge", "inner_fold_loss"]

_FULL = jax.lax.Precision.HIGHEST  # a TF32 Gram perturbs the solve by its condition number


def dual_ridge(x: jax.Array, y: jax.Array, lam: float) -> tuple[jax.Array, jax.Array]:
    """Differentiable ridge regression with a regularised bias: x (S, N), y (S, K) -> (W (N, K), b (K,)).

    ``[W; b] = Xₐᵀ (Xₐ Xₐᵀ + λ I)⁻¹ Y`` with ``Xₐ = [X, 1]``: the minimiser of
    ``‖Xₐ [W; b] - Y‖² + λ ‖[W; b]‖²``, as :func:`esl_mjx.models.esn.ridge` (float64 NumPy) solves it.
    """
    xa = jnp.concatenate([x, jnp.ones((x.shape[0], 1), x.dtype)], axis=1)
    return _dual_solution(xa, jnp.matmul(xa, xa.T, precision=_FULL), y, lam)


def _dual_solution(xa: jax.Array, gram: jax.Array, y: jax.Array, lam: float) -> tuple[jax.Array, jax.Array]:
    """``(W, b)`` from the rows ``xa`` (bias column included) and their Gram ``xa xaᵀ``."""
    k = gram + lam * jnp.eye(gram.shape[0], dtype=gram.dtype)
    w = jnp.matmul(xa.T, jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(k), y), precision=_FULL)
    return w[:-1], w[-1]


def inner_fold_loss(trainable: nnx.State, fixed: nnx.State, graphdef: nnx.GraphDef, inputs: jax.Array,
                    targets: jax.Array, key: jax.Array, lam: float, noise: float, noise_from: int = 0,
                    copies: int = NOISE_COPIES, loss: str = "chunks", gamma: float = 1e-3) -> jax.Array:
    """L(θ) of the module docstring, model units: inputs (D, W, d), targets (D, W, chunk, d), D ≥ 2.

    The fits see the windows and ``copies`` copies with Gaussian noise of std ``noise`` on every
    window from ``noise_from``; each drawing gets the same noise on its fed-back points. ``loss``:
    "chunks" (time-aligned squared error) or "soft_dtw" (smoothing ``gamma``, model units²).
    """
    if loss not in INNER_LOSSES:
        raise InvalidConfigError(f"loss={loss!r}: must be one of {', '.join(INNER_LOSSES)}")
    model = nnx.merge(graphdef, trainable, fixed)
    res = model.reservoir()
    n_demos, n_win = inputs.shape[:2]
    k_fit, k_draw = jax.random.split(key)
    mask = (jnp.arange(n_win) >= noise_from)[None, None, :, None]
    u = inputs[None] + mask * noise * jax.random.normal(k_fit, (copies + 1, *inputs.shape), inputs.dtype)
    u = u.at[0].set(inputs)  # copy 0 is the clean demo
    drive = input_drive(res, u) + model.embed(u)  # (C+1, D, W, N)

    def tf_step(x, d):
        x = leaky_step(res, x, d)
        return x, x
    _, xs = jax.lax.scan(tf_step, model.initialize_carry(u.shape[:2]), jnp.moveaxis(drive, 2, 0))
    xs = jnp.transpose(xs, (2, 1, 0, 3)).reshape(n_demos, -1, xs.shape[-1])  # (W, C+1, D, N) -> (D, (C+1) W, N)
    xa = jnp.concatenate([xs, jnp.ones((*xs.shape[:2], 1), xs.dtype)], axis=-1)
    ys = jnp.broadcast_to(targets.reshape(n_demos, 1, n_win, -1), (n_demos, copies + 1, n_win, targets[0, 0].size))
    ys = ys.reshape(n_demos, xa.shape[1], -1)
    # One Gram of every row; each fold's dual system is its block without demo j (a sixth of the work).
    gram = jnp.einsum("amn,bkn->ambk", xa, xa, precision=_FULL)
    draw_noise = noise * jax.random.normal(k_draw, (n_win, targets.shape[-1]), inputs.dtype)
    draw_noise = draw_noise * (jnp.arange(n_win) >= max(noise_from, 1))[:, None]  # the start is exact

    def fold_drawing(j):
        keep = jnp.arange(n_demos - 1) + (jnp.arange(n_demos - 1) >= j)  # every demo but j
        rows = (n_demos - 1) * xa.shape[1]
        w, b = _dual_solution(xa[keep].reshape(rows, -1), gram[keep][:, :, keep].reshape(rows, rows),
                              ys[keep].reshape(rows, -1), lam)

        def step(c, i):
            x, prev = c
            u_i = jnp.where(i == 0, inputs[j, 0], prev + draw_noise[i])
            x = leaky_step(res, x, input_drive(res, u_i) + model.embed(u_i))
            chunk = (jnp.matmul(x, w, precision=_FULL) + b).reshape(targets.shape[2:])
            return (x, chunk[-1]), chunk
        _, chunks = jax.lax.scan(step, (model.initialize_carry(), inputs[j, 0]), jnp.arange(n_win))
        return chunks

    drawn = jax.lax.map(fold_drawing, jnp.arange(n_demos))  # (D, W, chunk, d): demo j by the others' readout
    if loss == "chunks":
        return jnp.mean(jnp.sum((drawn - targets) ** 2, axis=-1))
    paths, demos = (a.reshape(n_demos, -1, a.shape[-1]) for a in (drawn, targets))
    return jnp.mean(jax.vmap(lambda p, q: soft_dtw_divergence(p, q, gamma))(paths, demos)) / paths.shape[1]
