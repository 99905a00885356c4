"""This machine's read bandwidth, measured STREAM-like: a float32 buffer read again and again, warm, each
way of reading it timed (the fastest of repeats: the bandwidth is the best the machine does).

One thread: NumPy ``sum`` (bound by its add chain, for reference), NumPy ``max``, BLAS ``dot(a, a)`` and
a jitted ``jnp.max`` (streaming reads). All cores (:data:`THREADED`): NumPy ``max`` on one slice per
core in threads (it releases the GIL), and a jitted vector-matrix product over the buffer (XLA's
multi-threaded gemv).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from bench.timing import wall_times

__all__ = ["THREADED", "read_gbps"]

THREADED = ("numpy max, threads", "jax gemv")  # the all-core ways


def read_gbps(nbytes: int, repeats: int, inner: int = 21) -> dict:
    """GB/s of reading a float32 buffer of ``nbytes`` each way, ``inner`` passes per timing (best of repeats)."""
    cols = 64
    a = np.random.default_rng(0).random(max(cols, nbytes // 4 // cols * cols), dtype=np.float32)
    j, m = jnp.asarray(a), jnp.asarray(a.reshape(-1, cols))
    jmax = jax.jit(lambda x: jax.lax.fori_loop(0, inner, lambda i, s: jnp.maximum(s, jnp.max(x + i)), -jnp.inf))
    # u (1, R) @ m (R, 64) reads m once; u depends on the last product, so no pass is hoisted or skipped
    jgemv = jax.jit(lambda m: jax.lax.fori_loop(
        0, inner, lambda i, s: 1e-3 * jnp.tanh(jnp.sum(jnp.matmul(jnp.full((1, m.shape[0]), s), m))), 0.0))
    cores = os.cpu_count() or 1
    halves = np.array_split(a, cores)
    pool = ThreadPoolExecutor(cores)
    ways = {"numpy sum": a.sum, "numpy max": a.max, "blas dot": lambda: a.dot(a),
            "numpy max, threads": lambda: list(pool.map(np.max, halves))}

    def passes(f):
        def run():
            for _ in range(inner):
                f()
        return run

    out = {name: inner * a.nbytes / min(wall_times(passes(f), repeats)) / 1e9 for name, f in ways.items()}
    out["jax max"] = inner * a.nbytes / min(wall_times(lambda: jmax(j).block_until_ready(), repeats)) / 1e9
    out["jax gemv"] = inner * a.nbytes / min(wall_times(lambda: jgemv(m).block_until_ready(), repeats)) / 1e9
    pool.shutdown()
    return out
