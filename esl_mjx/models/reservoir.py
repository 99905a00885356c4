"""The fixed reservoir: construction from a seed, spectral radius, sparse (ELL) format, step.

Construction follows the paper (Sec. 4.1.1 and App. C tables): adjacency ``A_ij ~ Bernoulli(p)``,
weights ``U[lo, hi]`` on the edges, scaled to unit spectral radius and then by ``S``;
``W_in ~ U[-s, s]``. Everything is drawn from ``numpy.random.default_rng(seed)``, and the
spectral radius comes from ARPACK's Arnoldi iteration with a fixed start vector, so the
same seed gives bit-identical matrices without a dense eigendecomposition.

The matrix is stored as a fixed-fan-in ELL layout: ``indices`` and ``values`` (N, k), row
``i`` holding its ``k`` column indices (padding: index 0, value 0). A step is a gather and
a row sum, O(N k) = O(nnz) work that vmaps over a batch and suits GPUs. The transposed
matrix is stored the same way, so the backward pass is a gather too (no scatter-add).

``topology="bernoulli"`` is the paper's sampling (rows have Binomial(N, p) entries, padded to
the longest row: 84 slots for 50 on average at N = 5000); ``topology="fixed"`` is the
union of ``k = round(p N)`` random permutation matrices, so every row and every column
holds ``k`` entries (minus the rare repeats) - the same density with no padding in either
layout, about 1.6x less work per step forward and backward.

Four implementations of the same product, chosen at trace time by :func:`set_matvec_backend`
(or ``ESL_MATVEC=auto|gather|native|host|pallas``): ``"gather"`` is the pure-JAX gather above (any
device, ``jax.export``-able); ``"native"`` is a C++ kernel behind an XLA FFI custom call
(:mod:`esl_mjx.models.ell_kernel`, CPU only, compiled on first use); ``"host"`` runs SciPy's CSR
kernel (padding dropped) through ``jax.pure_callback`` on matrices registered by
:func:`register_host` (every :func:`ell_from_csr` result is). All are jit-able, vmap-able and
differentiable through the same custom VJP with the transpose. XLA:CPU's gather sums each row
as one chain of dependent adds and SciPy pays a Python callback per step, so ``"auto"`` (the
default) uses ``"native"`` on the CPU (10-15x the gather for batches, docs/benchmarks.md),
``"host"`` (``"gather"`` for one state) where no C++ compiler works, ``"pallas"`` on a GPU
(:mod:`esl_mjx.models.pallas_kernel`: the leaky step with its sparse product in one Triton
launch) where its probe compiles, for batches of at least ``PALLAS_MIN_BATCH`` states (the gather
below), and ``"gather"`` elsewhere.

Spectral radius ``S >= 1`` is allowed with an :class:`EchoStatePropertyWarning` (the
echo-state diagnostic needs such reservoirs); ``S <= 0`` is refused.
"""

from __future__ import annotations

import collections
import math
import os
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from esl_mjx.models import ell_kernel, pallas_kernel
from esl_mjx.errors import InvalidConfigError

__all__ = [
    "Ell",
    "Reservoir",
    "input_drive",
    "EchoStatePropertyWarning",
    "check_hyperparameters",
    "check_reservoir_values",
    "sample_matrix",
    "estimate_spectral_radius",
    "ell_from_csr",
    "ell_to_dense",
    "build_reservoir",
    "ell_width",
    "ell_matvec",
    "leaky_step",
    "set_matvec_backend",
    "register_host",
    "matvec_backend",
    "runnable_backends",
]

_BACKENDS = ("auto", "gather", "native", "host", "pallas")
_backend = os.environ.get("ESL_MATVEC", "auto")
if _backend not in _BACKENDS:
    raise InvalidConfigError(f"ESL_MATVEC={_backend!r}: must be one of {', '.join(_BACKENDS)}")


def set_matvec_backend(name: str) -> str:
    """Selects ``"auto"``, ``"gather"``, ``"native"``, ``"host"`` or ``"pallas"`` for later traces;
    returns the previous one."""
    global _backend
    if name not in _BACKENDS:
        raise InvalidConfigError(f"matvec backend must be one of {', '.join(_BACKENDS)}, got {name!r}")
    old, _backend = _backend, name
    return old


def matvec_backend() -> str:
    """The implementation a trace made now would use: ``"gather"``, ``"native"``, ``"host"`` or ``"pallas"``."""
    if _backend != "auto":
        return _backend
    if jax.default_backend() != "cpu":
        return "pallas" if jax.default_backend() == "gpu" and pallas_kernel.available() else "gather"
    return "native" if ell_kernel.available() else "host"


def runnable_backends() -> list[str]:
    """The kernels a trace made now can run here, :func:`matvec_backend`'s ``"auto"`` choice first.

    On the CPU: ``"native"`` (where it builds), ``"host"``, ``"gather"``; on a GPU ``"pallas"`` (where
    it compiles) and ``"gather"``; elsewhere ``"gather"`` (``"pallas"`` runs on the CPU only interpreted).
    """
    if jax.default_backend() != "cpu":
        return (["pallas"] if jax.default_backend() == "gpu" and pallas_kernel.available() else []) + ["gather"]
    return (["native"] if ell_kernel.available() else []) + ["host", "gather"]


class EchoStatePropertyWarning(UserWarning):
    """A reservoir scaled to spectral radius >= 1 may not have the echo state property."""


class Ell(NamedTuple):
    """A sparse square matrix in ELL layout, with its transpose for the backward pass."""

    indices: jax.Array  # (N, k) int32 column of each stored entry
    values: jax.Array  # (N, k) float32, 0 where padded
    t_indices: jax.Array  # (N, k') int32, ELL of the transpose
    t_values: jax.Array  # (N, k') float32


class Reservoir(NamedTuple):
    """The fixed part of an echo state layer (a pytree of arrays: pass it as an argument)."""

    w: Ell  # W_dynamics, spectral radius S
    w_in: jax.Array  # (N, d_in) fixed input projection
    leak: jax.Array  # () leak rate alpha


def check_hyperparameters(n: int, p: float, leak: float, spectral_radius: float, input_scale: float) -> None:
    """Raises :class:`InvalidConfigError` naming the first bad value; warns for ``S >= 1``."""
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise InvalidConfigError(f"reservoir size must be an integer >= 2, got {n!r}")
    if not 0 < p <= 1:
        raise InvalidConfigError(f"connection probability p must be in (0, 1], got {p!r}")
    check_reservoir_values(leak, spectral_radius, input_scale, stacklevel=4)


def check_reservoir_values(leak: float, spectral_radius: float, input_scale: float, *, stacklevel: int = 3) -> None:
    """The bounds of the values a reservoir grid varies: ``0 < α <= 1``, ``S > 0``, ``input_scale >= 0``
    (0: a reservoir driven by ``f_θ`` alone). Raises :class:`InvalidConfigError` naming the first bad
    value; warns for ``S >= 1`` (the echo state property may fail).

    >>> check_reservoir_values(0.75, 0.95, 2.0)
    >>> check_reservoir_values(0.0, 0.95, 2.0)
    Traceback (most recent call last):
    ...
    esl_mjx.errors.InvalidConfigError: leak rate alpha must be in (0, 1], got 0.0
    """
    if not 0 < leak <= 1:
        raise InvalidConfigError(f"leak rate alpha must be in (0, 1], got {leak!r}")
    if not spectral_radius > 0:
        raise InvalidConfigError(f"spectral radius S must be > 0, got {spectral_radius!r}")
    if not input_scale >= 0:
        raise InvalidConfigError(f"input scale must be >= 0, got {input_scale!r}")
    if spectral_radius >= 1:
        warnings.warn(f"spectral radius S={spectral_radius} >= 1: the echo state property may fail",
                      EchoStatePropertyWarning, stacklevel=stacklevel)


def sample_matrix(rng: np.random.Generator, n: int, p: float, weight_range=(-0.5, 0.5),
                  topology: str = "bernoulli") -> sp.csr_matrix:
    """Sparse random weights: Bernoulli(p) adjacency (or fixed fan-in), ``U[lo, hi]`` entries."""
    lo, hi = weight_range
    if topology == "bernoulli":
        rows, cols = [], []
        for start in range(0, n, 1024):  # chunks keep the dense mask small
            r, c = np.nonzero(rng.random((min(1024, n - start), n)) < p)
            rows.append(r + start)
            cols.append(c)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
    elif topology == "fixed":  # k random permutations: every row AND column holds k entries
        k = max(1, int(round(p * n)))
        rows = np.tile(np.arange(n), k)
        cols = np.concatenate([rng.permutation(n) for _ in range(k)])
        _, first = np.unique(rows * n + cols, return_index=True)  # drop repeated (i, j) pairs
        keep = np.zeros(rows.shape[0], bool)
        keep[first] = True
        rows, cols = rows[keep], cols[keep]
    else:
        raise InvalidConfigError(f"topology must be 'bernoulli' or 'fixed', got {topology!r}")
    vals = rng.uniform(lo, hi, size=rows.shape[0])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def estimate_spectral_radius(w: sp.spmatrix, dense_below: int = 32) -> float:
    """Largest |eigenvalue| of ``w`` by Arnoldi (ARPACK) from the fixed start vector 1/sqrt(N).

    Small matrices (``N < dense_below``) use a dense eigendecomposition.
    """
    n = w.shape[0]
    if n < dense_below:
        return float(np.max(np.abs(np.linalg.eigvals(w.toarray()))))
    v0 = np.full(n, 1.0 / np.sqrt(n))
    vals = spla.eigs(w.astype(np.float64), k=1, which="LM", v0=v0, ncv=min(n - 1, 40),
                     tol=1e-10, maxiter=10 * n, return_eigenvectors=False)
    return float(np.abs(vals).max())


def _ell_rows(m: sp.csr_matrix, min_width: int = 0) -> tuple[np.ndarray, np.ndarray]:
    m = m.tocsr()
    m.sort_indices()
    counts = np.diff(m.indptr)
    k = max(1, int(counts.max()), min_width)
    n = m.shape[0]
    idx = np.zeros((n, k), np.int32)
    val = np.zeros((n, k), np.float32)
    slot = np.arange(m.nnz) - np.repeat(m.indptr[:-1], counts)  # position within its row
    row = np.repeat(np.arange(n), counts)
    idx[row, slot] = m.indices
    val[row, slot] = m.data
    return idx, val


def ell_from_csr(m: sp.csr_matrix, min_width: int = 0) -> Ell:
    """ELL layout of ``m`` and of its transpose, each at least ``min_width`` entries wide (more padding)."""
    idx, val = _ell_rows(m, min_width)
    t_idx, t_val = _ell_rows(m.T.tocsr(), min_width)
    e = Ell(jnp.asarray(idx), jnp.asarray(val), jnp.asarray(t_idx), jnp.asarray(t_val))
    register_host(e)
    return e


def ell_to_dense(e: Ell) -> jax.Array:
    """The dense (N, N) matrix (tests, the dense benchmark)."""
    n = e.indices.shape[0]
    return jnp.zeros((n, n), e.values.dtype).at[jnp.arange(n)[:, None], e.indices].add(e.values)


def build_reservoir(seed: int, n: int = 5000, p: float = 0.01, *, spectral_radius: float = 0.2,
                    leak: float = 0.25, input_scale: float = 0.1, in_dim: int = 2,
                    weight_range=(-0.5, 0.5), topology: str = "bernoulli", min_width: int = 0) -> Reservoir:
    """The paper's reservoir, deterministic in ``seed`` (defaults: App. C tables); ``min_width``: both ELL
    layouts padded to at least that many entries per row (the same matrix; see :func:`ell_width`)."""
    check_hyperparameters(n, p, leak, spectral_radius, input_scale)
    rng = np.random.default_rng(seed)
    w = sample_matrix(rng, n, p, weight_range, topology)
    rho = estimate_spectral_radius(w)
    if not rho > 0:
        raise InvalidConfigError(f"sampled reservoir (n={n}, p={p}, seed={seed}) is nilpotent: radius {rho}")
    w = w * (spectral_radius / rho)
    w_in = rng.uniform(-input_scale, input_scale, size=(n, in_dim)).astype(np.float32)
    return Reservoir(ell_from_csr(w, min_width), jnp.asarray(w_in), jnp.asarray(leak, jnp.float32))


def ell_width(seed: int, n: int = 5000, p: float = 0.01, weight_range=(-0.5, 0.5), topology: str = "bernoulli") -> int:
    """The ELL width :func:`build_reservoir` gives ``seed``: its matrix's fullest row or column.

    A Bernoulli reservoir's width is its own (75-84 at N = 5000), so each seed's programs have their
    own shapes and compile again; seeds built with ``min_width`` = the largest of theirs share them.
    Only the matrix is sampled (the first draws of ``seed``'s generator), not its spectral radius.

    >>> r = build_reservoir(3, 300, 0.05)
    >>> ell_width(3, 300, 0.05) == max(r.w.indices.shape[1], r.w.t_indices.shape[1])
    True
    """
    m = sample_matrix(np.random.default_rng(seed), n, p, weight_range, topology).tocsr()
    return max(1, int(np.diff(m.indptr).max()), int(np.diff(m.tocsc().indptr).max()))


def _gather_matvec(x, idx, val):
    """``sum_j val[i, j] x[..., idx[i, j]]``: x (..., N) -> (..., N).

    XLA:CPU gathers fast only from a 1-D operand, so one drawing (batch 1) squeezes to
    (N,); a batch gathers whole rows of the transposed state (N, B) -> (N, k, B), which is
    also the coalesced layout on GPUs.
    """
    batch, n = x.shape[:-1], x.shape[-1]
    size = math.prod(batch)
    if size == 1:
        return jnp.sum(x.reshape(n)[idx] * val, axis=-1).reshape(x.shape)
    xt = x.reshape(size, n).T  # (N, B)
    return jnp.sum(xt[idx] * val[..., None], axis=1).T.reshape(x.shape)  # (N, k, B) -> (N, B)


_FP_ROWS = 8  # rows of (indices, values) that identify a registered matrix
_HOST_CSR: "collections.OrderedDict[tuple, sp.csr_matrix]" = collections.OrderedDict()
_HOST_CSR_MAX = 64


def _fingerprint(idx: np.ndarray, val: np.ndarray) -> tuple:
    return (idx.shape, np.ascontiguousarray(idx).tobytes(), np.ascontiguousarray(val).tobytes())


def register_host(e: Ell) -> None:
    """Makes the ``"host"`` matvec know ``e`` (and its transpose) as compact SciPy CSR matrices.

    :func:`ell_from_csr` (hence :func:`build_reservoir`) registers every matrix it makes; an
    ELL assembled by hand must be registered before a ``"host"`` trace uses it. Matrices are
    recognised by their first rows (a fingerprint of ``8 x k`` entries), so the traced
    computation passes only those to the host, not the whole matrix.
    """
    for idx, val in ((e.indices, e.values), (e.t_indices, e.t_values)):
        idx, val = np.asarray(idx), np.asarray(val)
        n, k = idx.shape
        m = sp.csr_matrix((np.array(val, np.float32).ravel(), np.array(idx, np.int32).ravel(),
                           np.arange(0, n * k + 1, k)), shape=(n, n))
        m.eliminate_zeros()  # ELL padding: no work on the host
        key = _fingerprint(idx[:_FP_ROWS], val[:_FP_ROWS])
        _HOST_CSR[key] = m
        _HOST_CSR.move_to_end(key)
    while len(_HOST_CSR) > _HOST_CSR_MAX:
        _HOST_CSR.popitem(last=False)


def _host_csr_product(x, idx, val):
    """NumPy side of the host matvec: x (*Lx, *B, N), fingerprints idx/val (*L, 8, k) -> (*L', *B, N).

    ``L`` are vmapped axes of the matrix (``vmap_method="expand_dims"`` gives unbatched
    operands size-1 axes there), ``B`` are the state's own batch axes.
    """
    x, idx, val = np.asarray(x), np.asarray(idx), np.asarray(val)
    n = x.shape[-1]
    nl = idx.ndim - 2
    lead = np.broadcast_shapes(x.shape[:nl], idx.shape[:nl])
    rest = x.shape[nl:-1]
    xb = np.broadcast_to(x, (*lead, *rest, n)).reshape(-1, math.prod(rest), n)
    ib = np.broadcast_to(idx, (*lead, *idx.shape[-2:])).reshape(-1, *idx.shape[-2:])
    vb = np.broadcast_to(val, (*lead, *val.shape[-2:])).reshape(-1, *val.shape[-2:])
    out = np.empty(xb.shape, np.float32)
    for g in range(xb.shape[0]):
        m = _HOST_CSR.get(_fingerprint(ib[g], vb[g]))
        if m is None:
            raise InvalidConfigError("host matvec: this ELL matrix is not registered; call "
                                     "esl_mjx.models.reservoir.register_host(ell) or set_matvec_backend('gather')")
        out[g] = (m @ xb[g].T).T
    return out.reshape(*lead, *rest, n)


def _host_matvec(x, idx, val):
    fp_i, fp_v = idx[..., :_FP_ROWS, :], val[..., :_FP_ROWS, :]
    return jax.pure_callback(_host_csr_product, jax.ShapeDtypeStruct(x.shape, jnp.float32), x, fp_i, fp_v,
                             vmap_method="expand_dims")


# Below this many states "auto" keeps the gather on a GPU: the Pallas kernel is slower there (H200,
# 21 products: 0.58 vs 0.40 ms at batch 1, 2.7x faster at 64; docs/benchmarks.md).
PALLAS_MIN_BATCH = 64


def _kernel_for(x: jax.Array) -> str:
    """The kernel for states ``x`` (..., N): :func:`matvec_backend`, except that ``"auto"`` keeps the
    gather where it is the faster one for this many states."""
    backend = matvec_backend()
    if _backend == "auto":
        states = math.prod(x.shape[:-1])
        # one state (a batch-1 drawing): the callback's fixed cost per call outweighs SciPy's speed
        # (CPU, unloaded: ESL drawing 18.5 ms host vs 12.4 ms gather, docs/benchmarks.md, "The CPU's reservoir paths")
        if (backend == "host" and states == 1) or (backend == "pallas" and states < PALLAS_MIN_BATCH):
            return "gather"
    return backend


def _matvec(x, idx, val):
    if x.dtype != jnp.float32 or val.dtype != jnp.float32:  # the kernels are float32 (x64 mode: the gather)
        return _gather_matvec(x, idx, val)
    backend = _kernel_for(x)
    if backend == "native":
        return ell_kernel.ell_matvec_native(x, idx, val)
    if backend == "pallas":
        return pallas_kernel.matvec(x, idx, val)
    if backend == "host":
        return _host_matvec(x, idx, val)
    return _gather_matvec(x, idx, val)


@jax.custom_vjp
def ell_matvec(x: jax.Array, w: Ell) -> jax.Array:
    """``W x`` for x (..., N); the VJP w.r.t. ``x`` is ``W^T g`` by the same kernel.

    ``w`` is fixed: its cotangent is zero by design. The kernel (JAX gather, native, or SciPy on
    the host) is chosen at trace time, see :func:`set_matvec_backend`.
    """
    return _matvec(x, w.indices, w.values)


def _matvec_fwd(x, w):
    return _matvec(x, w.indices, w.values), w


def _matvec_bwd(w, g):
    zero_w = jax.tree.map(lambda a: np.zeros(a.shape, jax.dtypes.float0) if jnp.issubdtype(a.dtype, jnp.integer)
                          else jnp.zeros_like(a), w)
    return _matvec(g, w.t_indices, w.t_values), zero_w


ell_matvec.defvjp(_matvec_fwd, _matvec_bwd)


def input_drive(res: Reservoir, u: jax.Array) -> jax.Array:
    """The fixed input term ``W_in u``: u (..., d) -> (..., N), at full float32 precision (a GPU's
    default TF32 product would perturb every state a ridge readout is fitted on)."""
    return jnp.matmul(u, res.w_in.T, precision=jax.lax.Precision.HIGHEST)



def leaky_step(res: Reservoir, x: jax.Array, drive: jax.Array) -> jax.Array:
    """``(1 - a) x + a tanh(drive + W x)``; x, drive (..., N) (paper, Eqn. 4).

    With the ``"pallas"`` backend the whole step is one kernel (its own VJP; equal up to rounding)."""
    if (_kernel_for(x) == "pallas" and x.shape == jnp.shape(drive) and jnp.ndim(res.leak) == 0
            and x.dtype == jnp.result_type(drive) == res.w.values.dtype == jnp.float32):
        return pallas_kernel.leaky_step(x, drive, res.leak, *res.w)
    return (1 - res.leak) * x + res.leak * jnp.tanh(drive + ell_matvec(x, res.w))
