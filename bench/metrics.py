"""Fréchet over all 210 LASA demos against their shape's first demo: ours vs similaritymeasures.

``python -m bench.metrics [--oracle-pairs K]`` — ours is one ``jit(vmap(frechet))`` call
over all 210 pairs of 1000-point curves (timed after compilation, median of repeats); the
oracle is ``similaritymeasures.frechet_dist`` (a Python double loop) on the first K pairs
(all 210 by default), same run, same machine. Values are checked to agree, then the table
and the per-pair speed ratio are printed.
"""

from __future__ import annotations

import argparse
import sys
import importlib.util
import platform
import statistics
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx import lasa, metrics


def demo_pairs() -> tuple[np.ndarray, np.ndarray]:
    """(210, 1000, 2) demos and (210, 1000, 2) references (their shape's demo 0)."""
    shapes = lasa.load_all()
    demos = np.concatenate([s.pos for s in shapes])
    refs = np.concatenate([np.repeat(s.pos[:1], 7, axis=0) for s in shapes])
    return demos.astype(np.float32), refs.astype(np.float32)


def time_ours(a, b, repeats: int) -> tuple[float, float, np.ndarray]:
    fn = jax.jit(jax.vmap(metrics.frechet))
    t0 = time.perf_counter()
    out = np.asarray(fn(a, b))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(a, b).block_until_ready()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), compile_s, out


def time_oracle(a, b, k: int) -> tuple[float, np.ndarray]:
    import similaritymeasures

    t0 = time.perf_counter()
    out = np.array([similaritymeasures.frechet_dist(a[i], b[i]) for i in range(k)])
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    from eval.cli import run_cli

    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.metrics", description=__doc__.splitlines()[0])
    p.add_argument("--oracle-pairs", type=int, default=210)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    if args.repeats < 1 or args.oracle_pairs < 0:
        from esl_mjx.errors import InvalidConfigError

        bad = ("--repeats", args.repeats, ">= 1") if args.repeats < 1 else ("--oracle-pairs", args.oracle_pairs, ">= 0")
        raise InvalidConfigError(f"{bad[0]} must be {bad[2]}, got {bad[1]}")
    a, b = demo_pairs()
    ours_s, compile_s, ours = time_ours(jnp.asarray(a), jnp.asarray(b), args.repeats)
    per_ours = ours_s / len(a)
    print(f"device: {jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}")
    print(f"{'what':<42}{'pairs':>7}{'total s':>10}{'ms/pair':>10}")
    print(f"{'esl_mjx frechet, jit+vmap (median)':<42}{len(a):>7}{ours_s:>10.3f}{per_ours * 1e3:>10.2f}")
    print(f"{'  (first call incl. compile)':<42}{len(a):>7}{compile_s:>10.3f}{'':>10}")
    k = min(args.oracle_pairs, len(a))
    if k <= 0 or importlib.util.find_spec("similaritymeasures") is None:
        print("oracle skipped (similaritymeasures not installed or --oracle-pairs 0)")
        return
    oracle_s, oracle = time_oracle(a.astype(np.float64), b.astype(np.float64), k)
    err = np.max(np.abs(ours[:k] - oracle) / np.maximum(oracle, 1e-9))
    per_oracle = oracle_s / k
    print(f"{'similaritymeasures.frechet_dist':<42}{k:>7}{oracle_s:>10.3f}{per_oracle * 1e3:>10.2f}")
    print(f"speed ratio per pair (oracle / ours): {per_oracle / per_ours:.1f}x   max rel. difference: {err:.2e}")


if __name__ == "__main__":
    sys.exit(main())
