"""The ridge readout's float64 fit, host (NumPy / LAPACK) against device (JAX float64), side by side.

    python -m bench.ridge [--rows 20000 100000] [--nodes 5000] [--lams 7] [--quick]

One :func:`esl_mjx.models.esn.ridge_path` call per row count: ``--rows`` float32 states of
``--nodes`` nodes (as a multi-task inner fold of the paper's 10 letters: ~100 000 teacher-forced
windows, noisy copies included), 96 targets (a 48-point chunk), ``--lams`` penalties from one Gram
matrix. ``host`` copies the states to the host and forms the Gram matrix in float64 NumPy;
``device`` forms it where the states live, in float64 blocks (``jax.enable_x64``), and solves there.
Each row: the median of ``--repeats`` timed calls after one untimed call (the device path's compile),
the ratio to ``host``, and the largest difference of the fitted values between the two paths
(relative to their scale). On a CPU-only machine ``device`` is JAX's CPU backend.
"""

from __future__ import annotations

import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.learn.evaluation import device_name
from esl_mjx.models.esn import ridge_path
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main", "median_time", "size_args"]


def main(argv=None) -> int:
    return run_cli(_main, argv)


def median_time(fn, repeats: int) -> tuple[float, object]:
    """``(median seconds of repeats calls, the last result)`` after one untimed call (compile, caches)."""
    out = fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def size_args(prog: str, doc: str, rows: list[int], lams: int, lams_help: str, quick_help: str, argv):
    """The parsed ``--rows --nodes --lams --repeats --quick`` of a ridge benchmark; a size below 1 is refused."""
    from esl_mjx.errors import InvalidConfigError

    p = parser(prog, doc)
    p.add_argument("--rows", type=int, nargs="+", default=rows)
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--lams", type=int, default=lams, help=lams_help)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--quick", action="store_true", help=quick_help)
    args = p.parse_args(argv)
    for flag, vals in (("--rows", args.rows), ("--nodes", [args.nodes]), ("--lams", [args.lams]),
                       ("--repeats", [args.repeats])):
        if any(v < 1 for v in vals):
            raise InvalidConfigError(f"{flag} must be >= 1, got {vals}")
    return args


def _main(argv=None) -> None:
    args = size_args("bench.ridge", __doc__, [20000, 100000], 7, "penalties per call (1e-3 ... 1e3 in decades)",
                     "8000 rows of 2000 nodes, 1 repeat", argv)
    rows, nodes, repeats = ([8000], 2000, 1) if args.quick else (args.rows, args.nodes, args.repeats)
    lams = tuple(10.0 ** k for k in range(-3, -3 + args.lams))
    table = []
    for s in rows:
        k1, k2 = jax.random.split(jax.random.key(s))
        # reservoir-like states: tanh of correlated drives, so the Gram matrix is as ill-conditioned as theirs
        x = jnp.tanh(jax.random.normal(k1, (s, 64)) @ jax.random.normal(k2, (64, nodes)) * 0.3
                     + 0.1 * jax.random.normal(k2, (s, nodes)))
        y = jax.random.normal(k1, (s, 96))
        jax.block_until_ready((x, y))
        t_host, host = median_time(lambda: ridge_path(x, y, lams, on_device=False), repeats)
        t_dev, dev = median_time(lambda: ridge_path(x, y, lams, on_device=True), repeats)
        xa = np.concatenate([np.asarray(x[:4096], np.float64), np.ones((min(s, 4096), 1))], 1)  # a sample of rows
        diff = max(np.abs(xa @ np.concatenate([wd - wh, (bd - bh)[None]])).max()
                   / np.abs(xa @ np.concatenate([wh, bh[None]])).max() for (wh, bh), (wd, bd) in zip(host, dev))
        table.append((s, t_host, t_dev, diff))
        print(f"rows {s:7d}: host {t_host:8.2f} s, device {t_dev:8.2f} s, fits differ by {diff:.1e}", flush=True)
    print(f"\n| states (rows × {nodes} nodes) | λ per call | host float64 (s) | device float64 (s, {device_name()}) "
          "| host ÷ device | largest fit difference (relative) |\n|---|---|---|---|---|---|")
    for s, th, td, d in table:
        print(f"| {s} | {len(lams)} | {th:.2f} | {td:.2f} | {th / td:.1f} | {d:.1e} |")


if __name__ == "__main__":
    raise SystemExit(main())
