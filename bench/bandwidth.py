"""The memory floor of the batch-1 ESL drawing: its bytes over this machine's read bandwidth, beside the drawing.

    python -m bench.bandwidth [--nodes 5000] [--topology bernoulli] [--repeats 30] [--quick]

A batch-1 drawing of the S (21 queries) is a chain of dependent steps; each reads every array
of the forward pass once: the ELL ``indices`` and ``values`` (N, k), ``W_in``, and the dense
layers of ``f_theta`` (2 -> 48 -> N) and ``g_theta`` (N -> 48 -> 96). Nothing else is large (the state
is N floats). So no kernel can draw faster than ``21 x bytes / read bandwidth`` for that working
set, which (~5 MB) stays in this CPU's caches between steps.

The bandwidth is measured STREAM-like: reading a float32 buffer of exactly those bytes, again and
again (warm, as the drawing reads it). One thread: NumPy ``sum`` (bound by its add chain, shown
for reference), NumPy ``max``, BLAS ``dot(a, a)`` and a jitted ``jnp.max`` (streaming reads). All
cores: NumPy ``max`` on one slice per core in threads (it releases the GIL), and a jitted
vector-matrix product over the buffer (XLA's multi-threaded gemv). A 256 MB buffer gives the DRAM
figure. The fastest read of each kind is its bandwidth (a floor wants the best the machine does):
the one-thread floor binds a single-threaded drawing (the batch-1 kernels are), the all-core floor
any drawing. The drawing is timed in the same run (median and best of
``--repeats``, the ``ESL_MATVEC`` kernel in force) so the ratio drawing / floor comes from one run.
"""

from __future__ import annotations

import os

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from bench.read_bandwidth import THREADED, read_gbps
from bench.records import header
from bench.timing import wall_times
from esl_mjx.data.windows import Normaliser
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.learn.evaluation import device_name
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.rollout import make_rollout, n_queries
from esl_mjx.models import reservoir
from esl_mjx.run.cli import parser, run_cli

__all__ = ["drawing_bytes", "main"]

_NOT_READ = ("t_indices", "t_values", "norm")  # the transpose is the backward pass's; norm is 3 floats


def drawing_bytes(params) -> int:
    """Bytes one query reads: every parameter array but the transposed ELL (forward pass only)."""
    total = 0
    for path, leaf in jax.tree_util.tree_leaves_with_path(params):
        if not any(name in jax.tree_util.keystr(path) for name in _NOT_READ):
            total += int(np.prod(np.shape(leaf))) * np.dtype(leaf.dtype).itemsize
    return total


def _drawing_ms(cfg: RunConfig, repeats: int) -> tuple[float, float, int, str]:
    pol, params, _ = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))
    draw = make_rollout(pol, n_queries(1000, pol.stride), noisy=False)
    start = jnp.zeros((1, 2))
    times = [1e3 * t for t in wall_times(lambda: jax.block_until_ready(draw(params, start)), repeats)]
    return float(np.median(times)), min(times), drawing_bytes(params), reservoir.matvec_backend()


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = parser("bench.bandwidth", __doc__)
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--topology", default="bernoulli", choices=("bernoulli", "fixed"))
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--quick", action="store_true", help="5 repeats, no DRAM row")
    args = p.parse_args(argv)
    if args.nodes < 2 or args.repeats < 1:
        raise InvalidConfigError(f"--nodes must be >= 2 and --repeats >= 1, got {args.nodes}, {args.repeats}")
    repeats = 5 if args.quick else args.repeats
    cfg = RunConfig(model="esl", reservoir=ReservoirConfig(n_nodes=args.nodes, topology=args.topology))
    med, best, nbytes, kernel = _drawing_ms(cfg, repeats)
    queries = n_queries(1000, 48)
    rows = [("drawing's working set", nbytes, read_gbps(nbytes, repeats))]
    if not args.quick:
        rows.append(("DRAM (256 MB)", 256 << 20, read_gbps(256 << 20, max(3, repeats // 6), inner=2)))
    one = max(v for k, v in rows[0][2].items() if k not in THREADED and k != "numpy sum")
    allc = max(one, *(rows[0][2][k] for k in THREADED))
    floors = {"one thread": (one, 1e3 * queries * nbytes / (one * 1e9)),
              f"all {os.cpu_count()} cores": (allc, 1e3 * queries * nbytes / (allc * 1e9))}
    ways = list(rows[0][2])
    print("\n" + header(["buffer", "MB", *(f"{w} (GB/s)" for w in ways)]))
    for name, nb, r in rows:
        print(f"| {name} | {nb / 1e6:.2f} | {' | '.join(f'{r[w]:.1f}' for w in ways)} |")
    print(f"\n| ESL batch-1 drawing ({device_name()}, {args.topology}, N = {args.nodes}) | value |\n|---|---|")
    print(f"| bytes read per query | {nbytes / 1e6:.2f} MB |")
    print(f"| queries | {queries} |")
    for name, (bw, floor_ms) in floors.items():
        print(f"| floor, {name} = {queries} x bytes / {bw:.1f} GB/s | {floor_ms:.2f} ms |")
    print(f"| drawing, kernel {kernel}: median / best of {repeats} | {med:.2f} / {best:.2f} ms |")
    for name, (bw, floor_ms) in floors.items():
        print(f"| drawing / floor, {name} (median, best) | {med / floor_ms:.2f}x, {best / floor_ms:.2f}x |")


if __name__ == "__main__":
    raise SystemExit(main())
