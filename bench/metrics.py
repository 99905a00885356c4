"""Fréchet and DTW over all 210 LASA demos against their shape's first demo: ours vs similaritymeasures.

``python -m bench.metrics [--oracle-pairs K] [--metrics frechet,dtw]`` — ours is one
``jit(vmap(metric))`` call over all 210 pairs of 1000-point curves (timed after compilation,
median of repeats); the oracle is ``similaritymeasures.frechet_dist`` / ``similaritymeasures.dtw``
on the first K pairs (all 210 by default; DTW's oracle is slower, so ``--dtw-pairs`` caps it),
same run, same machine. Values are checked to agree, then the table and the per-pair speed
ratio are printed for each metric.
"""

from __future__ import annotations

import importlib.util
import sys
import platform
import statistics
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import lasa, metrics
from esl_mjx.run.cli import parser, run_cli

__all__ = ["ORACLES", "demo_pairs", "time_ours", "time_oracle", "main"]


def demo_pairs() -> tuple[np.ndarray, np.ndarray]:
    """(210, 1000, 2) demos and (210, 1000, 2) references (their shape's demo 0)."""
    shapes = lasa.load_all()
    demos = np.concatenate([s.pos for s in shapes])
    refs = np.concatenate([np.repeat(s.pos[:1], 7, axis=0) for s in shapes])
    return demos.astype(np.float32), refs.astype(np.float32)


ORACLES = {"frechet": "frechet_dist", "dtw": "dtw"}  # ours (esl_mjx.data.metrics) -> similaritymeasures


def time_ours(a, b, repeats: int, metric: str = "frechet") -> tuple[float, float, np.ndarray]:
    fn = jax.jit(jax.vmap(getattr(metrics, metric)))
    t0 = time.perf_counter()
    out = np.asarray(fn(a, b))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(a, b).block_until_ready()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), compile_s, out


def _distance(r) -> float:
    """similaritymeasures' distance: ``frechet_dist`` returns it, ``dtw`` returns ``(distance, path)``."""
    return float(r[0] if isinstance(r, tuple) else r)


def time_oracle(a, b, k: int, metric: str = "frechet") -> tuple[float, np.ndarray]:
    import similaritymeasures

    fn = getattr(similaritymeasures, ORACLES[metric])
    t0 = time.perf_counter()
    out = np.array([_distance(fn(a[i], b[i])) for i in range(k)])
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = parser("bench.metrics", __doc__)
    p.add_argument("--oracle-pairs", type=int, default=210)
    p.add_argument("--dtw-pairs", type=int, default=21, help="oracle pairs for DTW (at most --oracle-pairs)")
    p.add_argument("--metrics", default="frechet,dtw")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    names = [m.strip() for m in args.metrics.split(",") if m.strip()]
    if args.repeats < 1 or args.oracle_pairs < 0 or args.dtw_pairs < 0:
        bad = ("--repeats", args.repeats, ">= 1") if args.repeats < 1 else ("--oracle-pairs/--dtw-pairs",
                                                                           min(args.oracle_pairs, args.dtw_pairs), ">= 0")
        raise InvalidConfigError(f"{bad[0]} must be {bad[2]}, got {bad[1]}")
    if not names or any(m not in ORACLES for m in names):
        raise InvalidConfigError(f"--metrics must name some of {', '.join(ORACLES)}, got {args.metrics!r}")
    a, b = demo_pairs()
    print(f"device: {jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}")
    have_oracle = importlib.util.find_spec("similaritymeasures") is not None
    for metric in names:
        ours_s, compile_s, ours = time_ours(jnp.asarray(a), jnp.asarray(b), args.repeats, metric)
        per_ours = ours_s / len(a)
        print(f"{'what':<42}{'pairs':>7}{'total s':>10}{'ms/pair':>10}")
        print(f"{f'esl_mjx {metric}, jit+vmap (median)':<42}{len(a):>7}{ours_s:>10.3f}{per_ours * 1e3:>10.2f}")
        print(f"{'  (first call incl. compile)':<42}{len(a):>7}{compile_s:>10.3f}{'':>10}")
        k = min(args.oracle_pairs if metric == "frechet" else min(args.dtw_pairs, args.oracle_pairs), len(a))
        if k <= 0 or not have_oracle:
            print("oracle skipped (similaritymeasures not installed or 0 oracle pairs)")
            continue
        oracle_s, oracle = time_oracle(a.astype(np.float64), b.astype(np.float64), k, metric)
        err = np.max(np.abs(ours[:k] - oracle) / np.maximum(oracle, 1e-9))
        per_oracle = oracle_s / k
        print(f"{f'similaritymeasures.{ORACLES[metric]}':<42}{k:>7}{oracle_s:>10.3f}{per_oracle * 1e3:>10.2f}")
        print(f"{metric}: speed ratio per pair (oracle / ours): {per_oracle / per_ours:.1f}x   "
              f"max rel. difference: {err:.2e}")


if __name__ == "__main__":
    sys.exit(main())
