"""Ridge over a λ grid: one Cholesky per λ against one eigendecomposition, on one Gram matrix.

    python -m bench.ridge_lambdas [--rows 3570 4284 20000] [--nodes 5000] [--lams 5] [--repeats 3] [--quick]

The default single-task ESL (``esl``) fits every λ of its grid (0.1 ... 1000, five) on each of 13
training sets of 3,570-4,284 windows (docs/benchmarks.md); the multi-task inner folds have ~10⁵.
Per row count ``s``: reservoir-like float32 states (``s`` × ``--nodes``, as in ``bench.ridge``) with
a bias column, 96 targets, the system with fewer unknowns (dual ``X Xᵀ`` below ``nodes + 1`` rows,
else primal ``Xᵀ X``). Timed apart, median of ``--repeats`` after one untimed call: forming the
Gram matrix; ``cholesky``, one LAPACK Cholesky factorisation and solve per λ (what
:func:`esl_mjx.models.esn.ridge_path` does); ``eigh``, one symmetric eigendecomposition and a
diagonal rescale per λ (:func:`esl_mjx.models.esn.spectral_ridge`). Beside them, the rates in
GFLOP/s: the Gram matrix ``s P²`` (symmetric: half a product's), a Cholesky ``P³ / 3`` per λ (the copy and
the solves it also times not counted), and this BLAS's own rate on a float64 product of two ``P × P`` matrices (``2 P³``,
median of ``--repeats``); each ``÷ product's`` is the median over the repeats of the rate over the
rate of a product timed right after it: how close the fit is to the floor of its arithmetic here. The last column
is the largest difference of the fitted values ``X W`` between the two, relative to their scale.
"""

from __future__ import annotations

import esl_mjx  # noqa: F401  (XLA CPU flag)
import time

import numpy as np

from bench.ridge import median_time, size_args
from esl_mjx.models.esn import spd_solve, spectral_ridge
from esl_mjx.run.cli import run_cli

__all__ = ["main", "cholesky_path", "gflops", "paired_time"]


def main(argv=None) -> int:
    return run_cli(_main, argv)


def cholesky_path(gram: np.ndarray, rhs: np.ndarray, lams) -> np.ndarray:
    """``(G + λ I)⁻¹ R`` for every λ, one Cholesky each (:func:`esl_mjx.models.esn.spd_solve`, the solve of
    :func:`~esl_mjx.models.esn.ridge_path`): (L, P, K).

    >>> g = np.array([[2.0, 1.0], [1.0, 2.0]]); r = np.array([[1.0], [0.0]])
    >>> bool(np.allclose(cholesky_path(g, r, (1.0,))[0], np.linalg.solve(g + np.eye(2), r)))
    True
    """
    return np.stack([spd_solve(gram, lam, rhs) for lam in lams])


def paired_time(fn, ref, repeats: int) -> tuple[float, object, list[tuple[float, float]]]:
    """``(median seconds of fn, its last result, [(fn's, ref's seconds)] per repeat)``: each timed call of
    ``fn`` followed by one of ``ref``, after one untimed call of each."""
    out = fn()
    ref()
    pairs = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        t1 = time.perf_counter()
        ref()
        pairs.append((t1 - t, time.perf_counter() - t1))
    return float(np.median([a for a, _ in pairs])), out, pairs


def gflops(rows: int, unknowns: int, lams: int, t_gram: float, t_cho: float, t_gemm: float) -> tuple[float, float, float]:
    """GFLOP/s of the Gram matrix (``rows · P²``), of ``lams`` Choleskys (``P³ / 3`` each) and of a
    ``P × P`` product (``2 P³``) from their times in seconds.

    >>> gflops(1000, 1000, 3, 1.0, 1.0, 2.0)
    (1.0, 1.0, 1.0)
    """
    p = float(unknowns)
    return rows * p * p / t_gram / 1e9, lams * p ** 3 / 3 / t_cho / 1e9, 2 * p ** 3 / t_gemm / 1e9


def _states(s: int, nodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)  # tanh of correlated drives: a Gram matrix as ill-conditioned as theirs
    x = np.tanh(rng.standard_normal((s, 64)) @ rng.standard_normal((64, nodes)) * 0.3
                + 0.1 * rng.standard_normal((s, nodes))).astype(np.float32)
    xa = np.concatenate([x.astype(np.float64), np.ones((s, 1))], axis=1)
    return xa, rng.standard_normal((s, 96))


def _main(argv=None) -> None:
    args = size_args("bench.ridge_lambdas", __doc__, [3570, 4284, 20000], 5, "penalties per fit (0.1 ... in decades)",
                     "600 and 1500 rows of 1000 nodes, 1 repeat", argv)
    rows, nodes, repeats = ([600, 1500], 1000, 1) if args.quick else (args.rows, args.nodes, args.repeats)
    lams = tuple(10.0 ** k for k in range(-1, -1 + args.lams))
    print(f"| rows × {nodes} nodes | system | unknowns | λ | Gram (s) | cholesky (s) | eigh (s) | eigh ÷ cholesky "
          "| Gram GFLOP/s | ÷ product's | cholesky GFLOP/s | ÷ product's | P × P product GFLOP/s "
          "| largest fit difference (relative) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    for s in rows:
        xa, y = _states(s, nodes, s)
        dual = s < xa.shape[1]
        square = np.random.default_rng(0).standard_normal((xa.shape[1] if not dual else s,) * 2)
        product = lambda: square @ square
        t_gram, gram, r_gram = paired_time(lambda: xa @ xa.T if dual else xa.T @ xa, product, repeats)
        rhs = y if dual else xa.T @ y
        t_cho, w_cho, r_cho = paired_time(lambda: cholesky_path(gram, rhs, lams), product, repeats)
        t_eig, w_eig = median_time(lambda: spectral_ridge(gram, rhs, lams), repeats)
        t_gemm, _ = median_time(product, repeats)
        g_gram, g_cho, g_gemm = gflops(s, gram.shape[0], len(lams), t_gram, t_cho, t_gemm)
        # the rates against the product timed right after each call: this machine's speed drifts by
        # tens of percent between calls, so a rate is compared with its neighbour's
        p3 = 2.0 * gram.shape[0] ** 3
        rel = [float(np.median([gflops(s, gram.shape[0], len(lams), a, a, b)[k] / (p3 / b / 1e9) for a, b in r]))
               for k, r in ((0, r_gram), (1, r_cho))]
        rates = (g_gram, rel[0], g_cho, rel[1], g_gemm)
        fitted = lambda w: gram @ w if dual else xa @ w  # X W: X Xᵀ α (dual) or X W (primal)
        diff = max(np.abs(fitted(a) - fitted(b)).max() / np.abs(fitted(a)).max() for a, b in zip(w_cho, w_eig))
        print(f"| {s} | {'dual' if dual else 'primal'} | {gram.shape[0]} | {len(lams)} | {t_gram:.2f} | {t_cho:.2f} | "
              f"{t_eig:.2f} | {t_eig / t_cho:.2f} | " + " | ".join(f"{r:.2f}" if i in (1, 3) else f"{r:.1f}" for i, r in enumerate(rates)) + f" | {diff:.1e} |", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
