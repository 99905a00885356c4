"""The reservoir's ELL product and leaky step as Pallas kernels (Triton on a GPU, interpreted on the CPU).

The gather backend of :mod:`esl_mjx.models.reservoir` spends, per step, one XLA gather, one
row reduction and one elementwise fusion; at batch 1 on an H100 those launches, not the
~4 MB the step reads, set the time. Here one ``pallas_call`` does a whole step:

    y[b, i] = (1 - a) x[b, i] + a tanh(d[b, i] + sum_j val[i, j] x[b, idx[i, j]])

(or the bare product ``W x``). Pallas lowers to Triton there, where a ref indexed by an
integer array becomes a tensor of pointers (a gather load), so the ELL layout needs no dense
fallback. Triton wants power-of-two blocks: a program owns ``block_rows`` rows and walks the
``k`` stored entries in chunks of ``block_k``; the ragged ends (N, k not powers of two) are masked
loads with in-bounds addresses (masked slots read index 0, value 0, as the ELL padding does),
and outputs go to a buffer padded to whole blocks and sliced after, so no store is masked.

Two layouts:

* **SpMV** (batch < :data:`SPMM_MIN_BATCH`): grid (row blocks, states); each program
  gathers ``x[b, idx]`` for its (block_rows, block_k) tile.
* **SpMM** (batch >= :data:`SPMM_MIN_BATCH`): the state transposed to (N, B), grid (row blocks,
  batch blocks); a stored entry then gathers ``block_batch`` contiguous floats (coalesced).

Gradients (:func:`ell_matvec`, :func:`leaky_step`, each a ``jax.custom_vjp``): the VJP of
``W x`` is ``W^T g``, the same kernel on the stored transpose (no scatter). For the leaky step,
with ``z = tanh(d + W x)`` saved by the forward kernel and ``h = a (1 - z^2) g``:
``dx = (1 - a) g + W^T h``, ``dd = h``, ``da = sum g (z - x)``.

On the CPU (no Triton) the kernels run in Pallas interpret mode: exact but slow, for tests.
:func:`available` compiles a tiny kernel once on the GPU, so a Triton failure shows as one
:class:`PallasKernelWarning` and ``ESL_MATVEC=auto`` keeps the gather.
"""

from __future__ import annotations

import concurrent.futures
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plt

__all__ = ["PallasKernelWarning", "SPMM_MIN_BATCH", "available", "matvec", "leaky", "ell_matvec", "leaky_step"]

SPMM_MIN_BATCH = 64  # from here the transposed (N, B) layout gathers whole batch blocks
_SPMV_BLOCKS = (32, 32)  # (block_rows, block_k): 1024-element tiles, 157 programs per state at N = 5000
_SPMM_BLOCKS = (16, 8, 32)  # (block_rows, block_k, block_batch): 4096-element tiles
_state: dict = {}


class PallasKernelWarning(UserWarning):
    """The Pallas reservoir kernel does not compile on this GPU; the JAX gather is used."""


def _pow2_at_most(k: int, cap: int) -> int:
    """The largest power of two <= ``cap`` and < 2 k (a chunk no wider than needed)."""
    return min(cap, int(pl.next_power_of_2(max(1, k))))


def _interpret() -> bool:
    """Interpret mode off a GPU; ``_state["triton"]`` forces Triton (tests lower for CUDA on the CPU)."""
    return not _state.get("triton") and jax.default_backend() != "gpu"


def _call(kernel, grid, out_shape, args):
    params = None if _interpret() else plt.CompilerParams(num_warps=4, num_stages=1)
    return pl.pallas_call(kernel, grid=grid, out_shape=out_shape, interpret=_interpret(),
                          compiler_params=params)(*args)


def _row_sum(idx_ref, val_ref, gather, rows, n, k, block_k):
    """``sum_j val[r, j] * gather(idx[r, j])`` over the tile's rows, ``block_k`` entries at a time.

    ``gather`` maps an index tile (R, C) to values (R, C, ...); masked slots give index 0 and
    value 0 (addresses stay in bounds, the product is the ELL padding's 0)."""
    rmask = rows < n
    acc = None
    for c in range(pl.cdiv(k, block_k)):  # static: k / block_k is a handful of chunks
        cols = c * block_k + jnp.arange(block_k, dtype=jnp.int32)
        m = rmask[:, None] & (cols < k)[None, :]
        flat = jnp.where(m, rows[:, None] * k + cols[None, :], 0)
        ind = plt.load(idx_ref.at[flat], mask=m, other=0)
        v = plt.load(val_ref.at[flat], mask=m, other=0.0)
        xv = gather(ind)
        part = jnp.sum((v if xv.ndim == 2 else v[:, :, None]) * xv, axis=1)
        acc = part if acc is None else acc + part
    return acc


def _spmv(x, idx, val, drive, leak, save_z):
    """x (B, N) -> outputs (B, N) each: the product, or y (and z) of the leaky step."""
    b, n = x.shape
    k = idx.shape[1]
    br, bk = _SPMV_BLOCKS[0], _pow2_at_most(k, _SPMV_BLOCKS[1])
    nb = pl.cdiv(n, br)
    npad = nb * br
    fused = drive is not None

    def kernel(*refs):
        x_ref, idx_ref, val_ref = refs[:3]
        s = pl.program_id(1)
        rows = pl.program_id(0) * br + jnp.arange(br, dtype=jnp.int32)
        acc = _row_sum(idx_ref, val_ref, lambda ind: plt.load(x_ref.at[s * n + ind]), rows, n, k, bk)
        _epilogue(refs, acc, s * n + jnp.where(rows < n, rows, 0), s * npad + rows, fused, save_z)

    n_out = 1 + (fused and save_z)
    shape = jax.ShapeDtypeStruct((b * npad,), jnp.float32)
    args = [x.reshape(-1), idx.reshape(-1), val.reshape(-1)]
    if fused:
        args += [drive.reshape(-1), leak.reshape(1)]
    outs = _call(kernel, (nb, b), [shape] * n_out, args)
    return [o.reshape(b, npad)[:, :n] for o in outs]


def _epilogue(refs, acc, here, out, fused: bool, save_z: bool) -> None:
    """Stores ``W x`` (the product alone) or the leaky step ``(1 - a) x + a tanh(drive + W x)``
    (and ``tanh(...)`` for the VJP) at flat ``out``; ``here`` indexes this block's x and drive."""
    if not fused:
        plt.store(refs[3].at[out], acc)
        return
    x_ref, (d_ref, a_ref, y_ref) = refs[0], refs[3:6]
    a = a_ref[0]
    z = jnp.tanh(plt.load(d_ref.at[here]) + acc)
    plt.store(y_ref.at[out], (1 - a) * plt.load(x_ref.at[here]) + a * z)
    if save_z:
        plt.store(refs[6].at[out], z)


def _spmm(x, idx, val, drive, leak, save_z):
    """As :func:`_spmv`, on the transposed state (N, B): a stored entry gathers a batch block."""
    b, n = x.shape
    k = idx.shape[1]
    br, bk0, bb = _SPMM_BLOCKS
    bk = _pow2_at_most(k, bk0)
    nr, nbb = pl.cdiv(n, br), pl.cdiv(b, bb)
    rpad, bpad = nr * br, nbb * bb
    fused = drive is not None

    def kernel(*refs):
        x_ref, idx_ref, val_ref = refs[:3]
        rows = pl.program_id(0) * br + jnp.arange(br, dtype=jnp.int32)
        cb = pl.program_id(1) * bb + jnp.arange(bb, dtype=jnp.int32)
        cbs = jnp.where(cb < b, cb, 0)  # padded batch columns read state 0, are sliced off after
        acc = _row_sum(idx_ref, val_ref, lambda ind: plt.load(x_ref.at[ind[:, :, None] * b + cbs[None, None, :]]),
                       rows, n, k, bk)
        _epilogue(refs, acc, jnp.where(rows < n, rows, 0)[:, None] * b + cbs[None, :],
                  rows[:, None] * bpad + cb[None, :], fused, save_z)

    n_out = 1 + (fused and save_z)
    shape = jax.ShapeDtypeStruct((rpad * bpad,), jnp.float32)
    args = [x.T.reshape(-1), idx.reshape(-1), val.reshape(-1)]
    if fused:
        args += [drive.T.reshape(-1), leak.reshape(1)]
    outs = _call(kernel, (nr, nbb), [shape] * n_out, args)
    return [o.reshape(rpad, bpad)[:n, :b].T for o in outs]


def _run(x, idx, val, drive=None, leak=None, save_z=False):
    """Flattens x (..., N) to (B, N), picks the layout, restores the shape."""
    shape = x.shape
    x2 = x.reshape(-1, shape[-1]).astype(jnp.float32)
    d2 = None if drive is None else jnp.broadcast_to(drive, shape).reshape(x2.shape).astype(jnp.float32)
    a = None if leak is None else jnp.asarray(leak, jnp.float32)
    f = _spmm if x2.shape[0] >= SPMM_MIN_BATCH else _spmv
    outs = f(x2, idx.astype(jnp.int32), val.astype(jnp.float32), d2, a, save_z)
    return [o.reshape(shape) for o in outs]


def matvec(x: jax.Array, idx: jax.Array, val: jax.Array) -> jax.Array:
    """``out[..., i] = sum_j val[i, j] x[..., idx[i, j]]`` in one launch; no VJP of its own
    (:func:`esl_mjx.models.reservoir.ell_matvec` differentiates through the transpose)."""
    return _run(x, idx, val)[0]


def leaky(x, drive, leak, idx, val) -> jax.Array:
    """``(1 - a) x + a tanh(drive + W x)`` in one launch (no VJP: see :func:`leaky_step`)."""
    return _run(x, idx, val, drive, leak)[0]


def _zero_like(a):
    return np.zeros(a.shape, jax.dtypes.float0) if jnp.issubdtype(a.dtype, jnp.integer) else jnp.zeros_like(a)


@jax.custom_vjp
def ell_matvec(x, idx, val, t_idx, t_val):
    """``W x`` for x (..., N), W in ELL (idx, val) with its transpose (t_idx, t_val); VJP ``W^T g``."""
    return matvec(x, idx, val)


def _mv_fwd(x, idx, val, t_idx, t_val):
    return matvec(x, idx, val), (idx, val, t_idx, t_val)


def _mv_bwd(w, g):
    return (matvec(g, w[2], w[3]), *map(_zero_like, w))  # the matrix is fixed: zero cotangent


ell_matvec.defvjp(_mv_fwd, _mv_bwd)


def _unbroadcast(h, shape):
    """Sums ``h`` over the axes that broadcasting ``shape`` to ``h.shape`` created or stretched."""
    lead = h.ndim - len(shape)
    axes = tuple(range(lead)) + tuple(lead + i for i, s in enumerate(shape) if s == 1 and h.shape[lead + i] != 1)
    return jnp.sum(h, axis=axes, keepdims=True).reshape(shape) if axes else h


@jax.custom_vjp
def leaky_step(x, drive, leak, idx, val, t_idx, t_val):
    """``(1 - a) x + a tanh(drive + W x)``; x, drive (..., N), leak () (paper, Eqn. 4), one launch."""
    return leaky(x, drive, leak, idx, val)


def _ls_fwd(x, drive, leak, idx, val, t_idx, t_val):
    y, z = _run(x, idx, val, drive, leak, save_z=True)
    return y, (x, z, leak, drive, idx, val, t_idx, t_val)


def _ls_bwd(res, g):
    x, z, leak, drive, idx, val, t_idx, t_val = res
    h = leak * (1 - z * z) * g  # cotangent of the pre-activation d + W x
    gx = (1 - leak) * g + matvec(h, t_idx, t_val)
    gd = _unbroadcast(h, drive.shape)
    ga = jnp.sum(g * (z - x)).reshape(jnp.shape(leak)).astype(jnp.result_type(leak))
    return (gx, gd, ga, *map(_zero_like, (idx, val, t_idx, t_val)))


leaky_step.defvjp(_ls_fwd, _ls_bwd)


# A probe that fails on a tracer failed because of where it was asked, not because of the kernel.
_TRACE_ERRORS = (jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError,
                 jax.errors.TracerBoolConversionError, jax.errors.TracerIntegerConversionError,
                 jax.errors.UnexpectedTracerError)


def _probe() -> Exception | None:
    """Compiles and runs a tiny product against NumPy's: ``None`` if it is right, else the error."""
    try:
        rng = np.random.default_rng(0)
        idx = jnp.asarray(rng.integers(0, 64, (64, 5)), jnp.int32)
        val = jnp.asarray(rng.normal(size=(64, 5)), jnp.float32)
        x = jnp.asarray(rng.normal(size=(2, 64)), jnp.float32)
        got = np.asarray(jax.jit(matvec)(x, idx, val))
        want = np.einsum("ij,bij->bi", np.asarray(val), np.asarray(x)[:, np.asarray(idx)])
        if not np.allclose(got, want, atol=1e-4):
            raise RuntimeError(f"Pallas ELL kernel gave wrong values (max error {np.abs(got - want).max():.3g})")
    except Exception as e:  # a Triton lowering/compile error of any type: keep the gather
        return e
    return None


def available() -> bool:
    """Whether the kernel runs here: always in interpret mode on the CPU; on a GPU, a tiny
    step is compiled and checked against the dense product once (warns once if it fails).

    The backend is usually first asked for while a model step is being traced (``jit``, ``scan``,
    ``vmap``), where the probe's own ``jit`` would be staged into that trace and fail on a tracer.
    JAX's trace state is per thread, so the probe runs in a fresh thread: eagerly, wherever it is
    asked from. Only a verdict on the kernel is cached, never a failure caused by a tracer."""
    if "ok" not in _state:
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            error = pool.submit(_probe).result()
        if error is not None:
            warnings.warn(f"Pallas ELL kernel unavailable on {jax.default_backend()}: {type(error).__name__}: "
                          f"{error}", PallasKernelWarning, stacklevel=2)
        if isinstance(error, _TRACE_ERRORS):
            return False
        _state["ok"] = error is None
    return _state["ok"]
