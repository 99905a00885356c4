"""The Pallas reservoir kernel at the paper's size: checked against the gather and the dense matrix, then timed
per block shape (GPU; on the CPU it runs interpreted, only for a smoke test with ``--nodes 200 --p 0.05``).

    python -m bench.pallas_gpu [--nodes 5000] [--p 0.01] [--batch 1 64 1024] [--sweep [--no-check]] [--json FILE]

**Check** (always; exit status 1 if any error is over ``--atol``): for each topology and batch, the
product ``W x``, its gradient ``W^T g`` and the fused leaky step with its three gradients (state,
drive, leak), Pallas vs the JAX gather vs a dense float32 matmul at ``Precision.HIGHEST`` (a GPU's
default TF32 product would be off by ~1e-3). **Sweep** (``--sweep``): the 21-step chain
``x <- leaky(x, 1)`` (one fused launch per step) for each candidate block shape of both layouts,
median ms, beside the gather's. Each row is printed as it is measured; ``--json`` gets all of them.
"""

from __future__ import annotations

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp

from bench.pallas_blocks import sweep
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.evaluation import device_name
from esl_mjx.models import pallas_kernel as P
from esl_mjx.models import reservoir as R
from esl_mjx.run.cli import parser, run_cli

__all__ = ["check", "main"]

HI = jax.lax.Precision.HIGHEST


def _with_backend(name, fn, *args):
    old = R.set_matvec_backend(name)
    try:
        return jax.block_until_ready(jax.jit(lambda *a: fn(*a))(*args))  # a fresh jit: traced with this backend
    finally:
        R.set_matvec_backend(old)


def _ours(r, x, d, a):
    loss = lambda x, d, a: jnp.sum(jnp.sin(R.leaky_step(r._replace(leak=a), x, d)))
    return (R.ell_matvec(x, r.w), jax.grad(lambda x: jnp.sum(jnp.sin(R.ell_matvec(x, r.w))))(x),
            R.leaky_step(r._replace(leak=a), x, d), *jax.grad(loss, (0, 1, 2))(x, d, a))


def _by_dense(dense, x, d, a):
    mv = lambda x: jnp.matmul(x, dense.T, precision=HI)
    step = lambda x, d, a: (1 - a) * x + a * jnp.tanh(d + mv(x))
    return (mv(x), jax.grad(lambda x: jnp.sum(jnp.sin(mv(x))))(x), step(x, d, a),
            *jax.grad(lambda x, d, a: jnp.sum(jnp.sin(step(x, d, a))), (0, 1, 2))(x, d, a))


def check(res, batch: int) -> dict:
    """Max abs differences of Pallas vs gather and vs dense for product, leaky step and their gradients.

    The matrices enter every program as arguments: closed over, XLA constant-folds the (N, N) dense
    reference and its padding at compile time, which took minutes at N = 5000 on a GPU."""
    n = res.w.indices.shape[0]
    kx, kd = jax.random.split(jax.random.key(batch))
    x, d = jax.random.normal(kx, (batch, n)), jax.random.normal(kd, (batch, n))
    dense = R.ell_to_dense(res.w)
    got = _with_backend("pallas", _ours, res, x, d, res.leak)
    ref = _with_backend("gather", _ours, res, x, d, res.leak)
    den = jax.block_until_ready(jax.jit(_by_dense)(dense, x, d, res.leak))
    names = ("Wx", "W^T g", "leaky", "d/dx", "d/ddrive", "d/dleak")
    err = lambda a, b: float(jnp.max(jnp.abs(a - b)) / (1.0 if a.ndim else max(1.0, float(jnp.abs(b)))))
    return {name: {"vs_gather": err(g, r), "vs_dense": err(g, q)} for name, g, r, q in zip(names, got, ref, den)}


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> int:
    p = parser("bench.pallas_gpu", __doc__)
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--p", type=float, default=0.01, help="connectivity (the paper's 1%%)")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--sweep", action="store_true")
    p.add_argument("--no-check", action="store_true", help="sweep only")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--atol", type=float, default=1e-4)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.nodes < 2 or any(b < 1 for b in args.batch) or args.repeats < 1:
        raise InvalidConfigError(f"--nodes >= 2, --batch >= 1, --repeats >= 1: got {args.nodes}, {args.batch}, "
                                 f"{args.repeats}")
    print(f"device: {device_name()}; pallas available: {P.available()}; auto picks {R.matvec_backend()}", flush=True)
    out = {"device": device_name(), "checks": [], "sweep": []}
    worst = 0.0
    print("\n| topology (k) | batch | quantity | Pallas vs gather | Pallas vs dense |\n|---|---|---|---|---|")
    for topo in ("bernoulli", "fixed"):
        res = R.build_reservoir(0, n=args.nodes, p=args.p, topology=topo)
        for b in [] if args.no_check else args.batch:
            for name, e in check(res, b).items():
                worst = max(worst, e["vs_gather"], e["vs_dense"])
                out["checks"].append({"topology": topo, "batch": b, "quantity": name, **e})
                print(f"| {topo} ({res.w.indices.shape[1]}) | {b} | {name} | {e['vs_gather']:.2e} | "
                      f"{e['vs_dense']:.2e} |", flush=True)
            _save(args.json, out, worst, args.atol)  # as it goes: a time cap keeps the checks done
        if args.sweep and topo == "bernoulli":
            for b in args.batch:
                out["sweep"] += sweep(res, b, args.repeats)
    if out["sweep"]:
        print(f"\n| batch | kernel | blocks | ms per 21 fused steps ({device_name()}) |\n|---|---|---|---|")
        for r in out["sweep"]:
            ms = r["ms"] if isinstance(r["ms"], str) else f"{r['ms']:.3f}"
            print(f"| {r['batch']} | {r['kernel']} | {r['blocks']} | {ms} |")
    _save(args.json, out, worst, args.atol)
    print(f"\nworst error {worst:.2e} (tolerance {args.atol:g}): {'ok' if out['ok'] else 'FAILED'}")
    return 0 if out["ok"] else 1


def _save(path, out: dict, worst: float, atol: float) -> None:
    out["worst_error"], out["ok"] = worst, worst <= atol
    if path:
        from esl_mjx.run.atomic_write import write_json

        write_json(path, out)


if __name__ == "__main__":
    raise SystemExit(main())
