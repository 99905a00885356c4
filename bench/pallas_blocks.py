"""The Pallas reservoir kernel's block shapes, timed: the 21-step chain ``x <- leaky(x, 1)`` (one fused launch
per step) under each candidate block shape of the layout a batch uses, beside the pure-JAX gather.

A batch of at least ``SPMM_MIN_BATCH`` states takes the SpMM layout (``(block_rows, block_k, block_batch)``),
a smaller one the SpMV layout (``(block_rows, block_k)``); each candidate is set on
:mod:`esl_mjx.models.pallas_kernel` in turn (a fresh trace each) and its default put back after.
"""

from __future__ import annotations

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp

from esl_mjx.learn.evaluation import median_ms
from esl_mjx.models import pallas_kernel as P
from esl_mjx.models import reservoir as R

__all__ = ["SPMV_CANDIDATES", "SPMM_CANDIDATES", "sweep"]

SPMV_CANDIDATES = [(16, 32), (32, 32), (64, 32), (128, 32), (32, 16), (64, 64)]
SPMM_CANDIDATES = [(16, 8, 32), (32, 8, 32), (16, 16, 32), (8, 8, 64), (16, 8, 64), (32, 4, 32)]


def _chain(x, res):
    return jax.lax.scan(lambda x, _: (R.leaky_step(res, x, jnp.ones_like(x)), None), x, None, length=21)[0]


def sweep(res, batch: int, repeats: int) -> list[dict]:
    """Median ms of the 21-step fused chain per block shape of the layout this batch uses, and the gather's."""
    x = jax.random.uniform(jax.random.key(0), (batch, res.w.indices.shape[0]), minval=-1.0, maxval=1.0)
    spmm = batch >= P.SPMM_MIN_BATCH
    name, cands = ("_SPMM_BLOCKS", SPMM_CANDIDATES) if spmm else ("_SPMV_BLOCKS", SPMV_CANDIDATES)
    default = getattr(P, name)
    rows = []
    old = R.set_matvec_backend("gather")
    try:
        ms = median_ms(jax.jit(lambda x, r: _chain(x, r)), x, res, repeats=repeats)
        rows.append({"batch": batch, "kernel": "gather", "blocks": "-", "ms": ms})
        print(rows[-1], flush=True)
        R.set_matvec_backend("pallas")
        for blocks in cands:
            setattr(P, name, blocks)
            try:
                ms = median_ms(jax.jit(lambda x, r: _chain(x, r)), x, res, repeats=repeats)  # fresh trace
            except Exception as e:  # a shape Triton refuses: say so, keep sweeping
                ms = f"FAILED: {type(e).__name__}: {str(e)[:200]}"
            rows.append({"batch": batch, "kernel": "pallas", "blocks": str(blocks), "ms": ms})
            print(rows[-1], flush=True)
    finally:
        setattr(P, name, default)
        R.set_matvec_backend(old)
    return rows
