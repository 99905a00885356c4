"""Ridge over a λ grid: one Cholesky per λ against one eigendecomposition, on one Gram matrix.

    python -m bench.ridge_lambdas [--rows 3570 4284 20000] [--nodes 5000] [--lams 5] [--repeats 3] [--quick]

The default single-task ESL (``esl``) fits every λ of its grid (0.1 ... 1000, five) on each of 13
training sets of 3,570-4,284 windows (docs/benchmarks.md); the multi-task inner folds have ~10⁵.
Per row count ``s``: reservoir-like float32 states (``s`` × ``--nodes``, as in ``bench.ridge``) with
a bias column, 96 targets, the system with fewer unknowns (dual ``X Xᵀ`` below ``nodes + 1`` rows,
else primal ``Xᵀ X``). Timed apart, median of ``--repeats`` after one untimed call: forming the
Gram matrix; ``cholesky``, one LAPACK Cholesky factorisation and solve per λ (what
:func:`esl_mjx.models.esn.ridge_path` does); ``eigh``, one symmetric eigendecomposition and a
diagonal rescale per λ (:func:`esl_mjx.models.esn.spectral_ridge`). The last column is the largest
difference of the fitted values ``X W`` between the two, relative to their scale.
"""

from __future__ import annotations

import esl_mjx  # noqa: F401  (XLA CPU flag)
import numpy as np

from bench.ridge import median_time, size_args
from esl_mjx.models.esn import spd_solve, spectral_ridge
from esl_mjx.run.cli import run_cli

__all__ = ["main", "cholesky_path"]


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
          "| largest fit difference (relative) |\n|---|---|---|---|---|---|---|---|---|", flush=True)
    for s in rows:
        xa, y = _states(s, nodes, s)
        dual = s < xa.shape[1]
        t_gram, gram = median_time(lambda: xa @ xa.T if dual else xa.T @ xa, repeats)
        rhs = y if dual else xa.T @ y
        t_cho, w_cho = median_time(lambda: cholesky_path(gram, rhs, lams), repeats)
        t_eig, w_eig = median_time(lambda: spectral_ridge(gram, rhs, lams), repeats)
        fitted = lambda w: gram @ w if dual else xa @ w  # X W: X Xᵀ α (dual) or X W (primal)
        diff = max(np.abs(fitted(a) - fitted(b)).max() / np.abs(fitted(a)).max() for a, b in zip(w_cho, w_eig))
        print(f"| {s} | {'dual' if dual else 'primal'} | {gram.shape[0]} | {len(lams)} | {t_gram:.2f} | {t_cho:.2f} | "
              f"{t_eig:.2f} | {t_eig / t_cho:.2f} | {diff:.1e} |", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
