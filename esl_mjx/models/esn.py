"""The ESN baseline (paper, Sec. 5.2.1): the same reservoir and sampling, a linear readout fit
in closed form by ridge regression on teacher-forced states.

An ESN is an :class:`~esl_mjx.models.esl.EchoStateLayer` whose ``f_θ`` is zero and whose ``g_θ``
is linear (``W_out [x; 1]``), so it shares the layer's step and rollout code exactly.
The readout is solved, not trained: ``W = argmin |[X 1] W - Y|² + λ|W|²`` over the states
of every window of every demo, after dropping ``washout`` leading windows per demo.
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.esl import EchoStateLayer, ridge_linear
from esl_mjx.models.reservoir import Reservoir, matvec_backend

__all__ = ["ZeroEmbedding", "LinearReadout", "build_esn", "harvest_states", "harvest", "ridge", "ridge_path",
           "spd_solve", "spectral_ridge", "readout_rows", "fit_readout", "fit_readout_path", "set_readout", "ROW_CHUNK"]


class ZeroEmbedding(nnx.Module):
    """``f_θ ≡ 0``: the ESN drives its reservoir with ``W_in u`` alone."""

    def __init__(self, n: int):
        self.n = n

    def __call__(self, u: jax.Array, task=None) -> jax.Array:
        return jnp.zeros((*u.shape[:-1], self.n), u.dtype)


class LinearReadout(nnx.Module):
    """``W_out x + b`` reshaped to a chunk (..., chunk, d)."""

    def __init__(self, n: int, chunk: int, out_dim: int, *, rngs: nnx.Rngs):
        self.linear = ridge_linear(n, chunk * out_dim, rngs=rngs)
        self.chunk, self.out_dim = chunk, out_dim

    def __call__(self, x: jax.Array) -> jax.Array:
        return self.linear(x).reshape(*x.shape[:-1], self.chunk, self.out_dim)


def build_esn(reservoir: Reservoir, chunk: int = 48, dim: int = 2) -> EchoStateLayer:
    """An unfitted ESN (zero readout) on ``reservoir``."""
    n = reservoir.w_in.shape[0]
    return EchoStateLayer(reservoir, ZeroEmbedding(n), LinearReadout(n, chunk, dim, rngs=nnx.Rngs(0)))


def harvest_states(layer: EchoStateLayer, inputs: jax.Array) -> jax.Array:
    """Teacher-forced states x(i) (D, W, N) for window inputs (D, W, d), from the zero state."""
    def step(x, u):
        x, _ = layer(x, u)
        return x, x
    _, xs = jax.lax.scan(step, layer.initialize_carry(inputs.shape[:1]), jnp.swapaxes(inputs, 0, 1))
    return jnp.swapaxes(xs, 0, 1)


def ridge(x, y, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Ridge regression with a (regularised) bias column: x (S, N), y (S, K) -> (W (N, K), b (K,)).

    A one-off fit in float64 NumPy, solving the smaller of the primal (N+1) and dual (S)
    normal equations; both give the same minimiser. The system is symmetric positive
    definite for ``lam > 0``: a Cholesky solve (a third of LU's work: 0.88 -> 0.37 s for the
    4200-window dual of all 210 demos here); LU where Cholesky fails (``lam = 0``, rank-deficient).
    """
    if lam < 0:
        raise InvalidConfigError(f"ridge penalty must be >= 0, got {lam!r}")
    return ridge_path(x, y, (lam,))[0]


def ridge_path(x, y, lams, on_device: bool | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`ridge` at every λ of ``lams``: x (S, N), y (S, K) -> [(W (N, K), b (K,))], the same numbers.

    The Gram matrix (the costly part: S·N² for the primal) is formed once; each λ adds one Cholesky
    factorisation of it. One eigendecomposition (:func:`spectral_ridge`) would serve every λ, but at
    N = 5000 it costs more than a λ grid's factorisations (docs/benchmarks.md, "Ridge over λ").
    ``on_device`` (default: ``ESL_MJX_RIDGE_ON_DEVICE`` = 1 / 0 if set, else when JAX's backend is not
    the CPU) forms it and solves on the accelerator in float64 (:func:`_ridge_path_on_device`);
    otherwise float64 NumPy / LAPACK on the host.
    """
    if any(not lam >= 0 for lam in lams):
        raise InvalidConfigError(f"ridge penalties must be >= 0, got {list(lams)!r}")
    if on_device is None:
        env = os.environ.get("ESL_MJX_RIDGE_ON_DEVICE", "")
        on_device = env == "1" if env in ("0", "1") else jax.default_backend() != "cpu"
    if on_device:
        return _ridge_path_on_device(x, y, lams)
    x, y = np.asarray(x), np.asarray(y, np.float64)
    xa = np.empty((x.shape[0], x.shape[1] + 1))  # (S, N+1) float64, filled in place: one pass, no concatenated copy
    xa[:, :-1], xa[:, -1] = x, 1.0
    dual = xa.shape[0] < xa.shape[1]  # dual: W = Xᵀ (X Xᵀ + λ I)⁻¹ Y
    gram = xa @ xa.T if dual else xa.T @ xa
    rhs = y if dual else xa.T @ y
    work = np.empty_like(gram)  # one buffer for every λ's factorisation (fresh pages per λ cost a copy's time again)
    sols = [spd_solve(gram, lam, rhs, work) for lam in lams]
    w = np.concatenate(sols, axis=1)  # (P, L K): the dual's Xᵀ product once for every λ
    w = xa.T @ w if dual else w
    k = y.shape[1]
    return [(w[:-1, i * k:(i + 1) * k], w[-1, i * k:(i + 1) * k]) for i in range(len(lams))]


ROW_CHUNK = 8192  # rows of X per accumulated Gram block on the device: 8192 × 5001 float64 is 330 MB


def _augment(x: jax.Array) -> jax.Array:
    return jnp.concatenate([x.astype(jnp.float64), jnp.ones((x.shape[0], 1), jnp.float64)], axis=1)


@jax.jit
def _accumulate(gram: jax.Array, rhs: jax.Array, x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    xa = _augment(x)
    return gram + xa.T @ xa, rhs + xa.T @ y.astype(jnp.float64)


@jax.jit
def _device_solve(gram: jax.Array, lam: jax.Array, rhs: jax.Array) -> jax.Array:
    a = gram + lam * jnp.eye(gram.shape[0], dtype=gram.dtype)
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), rhs)


def _ridge_path_on_device(x, y, lams, rows: int | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`ridge_path` computed by JAX in float64 (``jax.enable_x64``) where ``x`` lives.

    The primal Gram ``Σ_c Xₐ,cᵀ Xₐ,c`` is accumulated over blocks of ``rows`` rows (default
    :data:`ROW_CHUNK`: the states never exist in float64 whole), the dual one is ``Xₐ Xₐᵀ``; one
    Cholesky solve per λ. Float64 products take no TF32 shortcut, so the fit is the host's to
    rounding (``tests/test_precision.py``). Where Cholesky fails (not positive definite in floating
    point: ``λ = 0``, rank-deficient) that λ is solved on the host (:func:`spd_solve`). Why: a multi-task inner fold
    fits ~10⁵ states of 5000 nodes, 2.5·10¹² flops for the host's float64 Gram, which a GPU's float64
    units form without the host (``bench/ridge.py`` measures both)."""
    rows = rows or ROW_CHUNK
    with jax.enable_x64(True):
        x, y = jnp.asarray(x), jnp.asarray(y)
        s, n = x.shape
        dual = s < n + 1
        if dual:
            xa = _augment(x)
            gram, rhs = xa @ xa.T, y.astype(jnp.float64)
        else:
            gram = jnp.zeros((n + 1, n + 1), jnp.float64)
            rhs = jnp.zeros((n + 1, y.shape[1]), jnp.float64)
            for i in range(0, s, rows):
                gram, rhs = _accumulate(gram, rhs, x[i:i + rows], y[i:i + rows])
        out = []
        for lam in lams:
            w = _device_solve(gram, jnp.float64(lam), rhs)
            if not bool(jnp.isfinite(w).all()):  # Cholesky failed: the host's solve, LU where Cholesky fails there too
                w = jnp.asarray(spd_solve(np.array(gram), lam, np.asarray(rhs)))
            w = np.asarray(xa.T @ w if dual else w)
            out.append((w[:-1], w[-1]))
    return out


def spd_solve(gram: np.ndarray, lam: float, rhs: np.ndarray, work: np.ndarray | None = None) -> np.ndarray:
    """``(gram + lam I)⁻¹ rhs`` for a symmetric Gram matrix, which is left as it is.

    ``gram + lam I`` is factored in ``work`` (a C-ordered array of its shape, overwritten; default a new
    one), by LAPACK on its transpose in place: of a C-ordered symmetric matrix that is the same matrix,
    Fortran-ordered, so no copy is made (``scipy.linalg.cho_factor`` copies a C-ordered one first).
    Where Cholesky fails (not positive definite in floating point) an LU solve of ``gram + lam I``.
    """
    work = np.empty_like(gram, order="C") if work is None else work
    np.copyto(work, gram)
    work[np.diag_indices_from(work)] += lam
    factor, info = scipy.linalg.lapack.dpotrf(work.T, lower=1, overwrite_a=1, clean=0)
    if info == 0:
        out, info = scipy.linalg.lapack.dpotrs(factor, rhs, lower=1)
        if info == 0:
            return out
    np.copyto(work, gram)
    work[np.diag_indices_from(work)] += lam
    return np.linalg.solve(work, rhs)


def spectral_ridge(gram: np.ndarray, rhs: np.ndarray, lams) -> np.ndarray:
    """``(G + λ I)⁻¹ R`` for every λ of ``lams`` from one eigendecomposition: gram (P, P), rhs (P, K) -> (L, P, K).

    With ``G = V diag(e) Vᵀ`` (symmetric positive semi-definite: a Gram matrix ``XᵀX`` or ``XXᵀ``),

        (G + λ I)⁻¹ R = V diag(1 / (e + λ)) Vᵀ R,

    so after one ``eigh`` and one ``Vᵀ R`` each λ is a diagonal rescale and one product with ``V``.
    Eigenvalues below 0 are rounding of a singular Gram matrix and are taken as 0. Float64 throughout;
    for ``λ > 0`` it is the direct solve to rounding times the condition number of ``G + λ I``
    (``tests/test_ridge_path.py``). It pays where λ are many and the factorisation is small (the dual
    systems of :mod:`esl_mjx.learn.grid_search`); :func:`ridge_path` says why the primal keeps Cholesky.

    >>> g = np.array([[2.0, 1.0], [1.0, 2.0]]); r = np.array([[1.0], [0.0]])
    >>> w = spectral_ridge(g, r, (0.0, 1.0))
    >>> bool(np.allclose(w[1], np.linalg.solve(g + np.eye(2), r)))
    True
    >>> np.round(w[0].ravel(), 6).tolist()  # λ = 0: G⁻¹ R
    [0.666667, -0.333333]
    """
    e, v = np.linalg.eigh(np.asarray(gram, np.float64))
    vtr = v.T @ np.asarray(rhs, np.float64)
    e = np.maximum(e, 0)
    return np.stack([v @ (vtr / (e + lam)[:, None]) for lam in lams])


def harvest(graphdef: nnx.GraphDef, states: tuple, inputs: jax.Array) -> jax.Array:
    """:func:`harvest_states` of ``nnx.merge(graphdef, *states)``, compiled once per structure, matvec
    backend and shapes: every fit of a λ selection (its inner folds, and other seeds of one ELL width)
    reuses it, where an eager ``lax.scan`` compiles its new body each call. The backend is read while
    tracing, so it is part of the key."""
    return _harvest(graphdef, matvec_backend(), tuple(states), jnp.asarray(inputs))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _harvest(graphdef: nnx.GraphDef, backend: str, states: tuple, inputs: jax.Array) -> jax.Array:
    return harvest_states(nnx.merge(graphdef, *states), inputs)


def readout_rows(layer: EchoStateLayer, inputs: jax.Array, targets: jax.Array,
                 washout: int = 0) -> tuple[jax.Array, jax.Array]:
    """What the readout is fitted on: teacher-forced states x (S, N) and chunk targets y (S, chunk·d) of
    windows inputs (D, W, d), targets (D, W, chunk, d), ``washout`` leading windows per demo dropped."""
    if not 0 <= washout < inputs.shape[1]:
        raise InvalidConfigError(f"washout={washout} must be in [0, {inputs.shape[1]}) windows")
    graphdef, state = nnx.split(layer)
    xs = harvest(graphdef, (state,), inputs)[:, washout:]  # (D, W', N)
    ys = targets[:, washout:].reshape(*xs.shape[:2], -1)  # (D, W', chunk*d)
    return xs.reshape(-1, xs.shape[-1]), ys.reshape(-1, ys.shape[-1])


def fit_readout_path(layer: EchoStateLayer, inputs: jax.Array, targets: jax.Array, lams,
                     washout: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`fit_readout` at every λ of ``lams`` from one harvest of states and one Gram matrix
    (:func:`ridge_path`): ``[(W (N, K), b (K,))]``, the numbers of one fit per λ. ``layer`` is not changed."""
    return ridge_path(*readout_rows(layer, inputs, targets, washout), lams)


def set_readout(layer: EchoStateLayer, w: np.ndarray, b: np.ndarray) -> EchoStateLayer:
    """Writes a ridge solution (W (N, K), b (K,)) into the readout's linear map, in place."""
    layer.readout.linear.kernel[...] = jnp.asarray(w, jnp.float32)
    layer.readout.linear.bias[...] = jnp.asarray(b, jnp.float32)
    return layer


def fit_readout(layer: EchoStateLayer, inputs: jax.Array, targets: jax.Array, lam: float,
                washout: int = 0) -> EchoStateLayer:
    """Fits the readout in place on windows: inputs (D, W, d), targets (D, W, chunk, d)."""
    return set_readout(layer, *ridge(*readout_rows(layer, inputs, targets, washout), lam))
