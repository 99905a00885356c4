"""The reservoir product alone: 21 dependent steps ``x <- tanh(W x + 1)``, per kernel, side by side.

    python -m bench.matvec [--batch 1 7 64 1024] [--nodes 5000] [--topology bernoulli fixed] [--quick]

One compiled ``lax.scan`` of 21 steps (a whole drawing's queries) over a batch of states, the
paper's reservoir (1% connectivity, ELL layout). Kernels: ``native`` (the C++ FFI kernel,
CPU), ``host`` (SciPy through ``pure_callback``, CPU), ``gather`` (pure JAX, any device). The
``+ 1`` keeps the states away from 0, where subnormal numbers would distort the timing.
Median of repeats; each row's ratio is to the first kernel.
"""

from __future__ import annotations


import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp

from esl_mjx.models import reservoir
from esl_mjx.learn.evaluation import device_name, median_ms
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]

STEPS = 21


def _fresh_scan():
    """A new jit of the 21-step scan, so that it is traced with the kernel set now."""

    @jax.jit
    def run(x, w):
        return jax.lax.scan(lambda x, _: (jnp.tanh(reservoir.ell_matvec(x, w) + 1.0), None), x, None, length=STEPS)[0]

    return run


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = parser("bench.matvec", __doc__)
    p.add_argument("--batch", type=int, nargs="+", default=[1, 7, 64, 1024])
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--topology", nargs="+", default=["bernoulli", "fixed"], choices=("bernoulli", "fixed"))
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--quick", action="store_true", help="batches 1 and 64, Bernoulli, 5 repeats")
    args = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    for flag, vals in (("--batch", args.batch), ("--nodes", [args.nodes]), ("--repeats", [args.repeats])):
        if any(v < 1 for v in vals):
            raise InvalidConfigError(f"{flag} must be >= 1, got {vals}")
    batches = [1, 64] if args.quick else args.batch
    topologies = ["bernoulli"] if args.quick else args.topology
    repeats = 5 if args.quick else args.repeats
    kernels = reservoir.runnable_backends()
    rows = []
    for topo in topologies:
        res = reservoir.build_reservoir(0, n=args.nodes, topology=topo)
        for b in batches:
            x = jax.random.uniform(jax.random.key(b), (b, args.nodes), minval=-1.0, maxval=1.0)
            for kernel in kernels:
                old = reservoir.set_matvec_backend(kernel)
                try:
                    ms = median_ms(_fresh_scan(), x, res.w, repeats=max(2, repeats // (1 + b // 256)))
                finally:
                    reservoir.set_matvec_backend(old)
                rows.append((topo, res.w.indices.shape[1], b, kernel, ms))
                print(f"{topo:9s} batch {b:5d} {kernel:7s} {ms:9.2f} ms", flush=True)
    print(f"\n| topology (ELL width) | batch | kernel | ms per {STEPS} steps ({device_name()}) | us per state-step | "
          f"x {kernels[0]} |\n|---|---|---|---|---|---|")
    for topo, k, b, kernel, ms in rows:
        ref = next(r[4] for r in rows if r[0] == topo and r[2] == b)
        print(f"| {topo} ({k}) | {b} | {kernel} | {ms:.2f} | {1e3 * ms / (STEPS * b):.1f} | {ms / ref:.2f} |")


if __name__ == "__main__":
    raise SystemExit(main())
