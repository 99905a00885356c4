"""Whole-drawing latency of every model: one compiled ``lax.scan`` per drawing (21 queries; 42 for FF+Ens).

    python -m bench.latency [--batch 1 1024] [--repeats 50] [--nodes 5000] [--dense] [--unroll 1 all] [--quick]

Prints a table: model x reservoir (Bernoulli / fixed-fan-in ELL, through the SciPy host
kernel, the pure-JAX gather and, on the CPU, the native FFI kernel; ``--dense``: a dense (N, N) matmul reservoir) x batch,
median ms. Untrained weights: latency does not depend on the values. Runs on CPU or GPU
(JAX 0.10-0.11; the host kernel only where the default device is the CPU).
``--unroll``: the drawing's ``lax.scan`` unroll factors to time (``all``: straight-line code, no
loop; a GPU can then launch the whole drawing as one CUDA graph). ``--quick``: batch 1 only, 10 repeats, Bernoulli only, no dense (well under 2 minutes).
"""

from __future__ import annotations

import argparse

import esl_mjx  # noqa: F401
import jax.numpy as jnp
from flax import nnx

from esl_mjx.models import reservoir
from esl_mjx.learn.evaluation import device_name, median_ms
from esl_mjx.models.policy import Policy
from esl_mjx.learn.policies import init_policy
from esl_mjx.models.reservoir import Ell
from esl_mjx.learn.rollout import make_rollout, n_queries
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.data.windows import Normaliser, denormalise, normalise
from esl_mjx.run.cli import parser, run_cli

__all__ = ["dense_policy", "main"]


def dense_policy(policy: Policy, params, graphdef):
    """The same model with ``W x`` as a dense (N, N) matmul: (policy, params with ``"dense"``)."""
    fx = params["fixed"]
    w = reservoir.ell_to_dense(Ell(fx["indices"][...], fx["values"][...], fx["t_indices"][...], fx["t_values"][...]))

    def init(p, batch_shape):
        return policy.init_carry(p, batch_shape)

    def step(p, carry, position):
        model = nnx.merge(graphdef, p["trainable"], p["fixed"])
        u = normalise(position, p["norm"])
        drive = u @ model.w_in[...].T + model.embed(u)
        a = model.leak[...]
        x = (1 - a) * carry + a * jnp.tanh(drive + carry @ p["dense"].T)
        return x, denormalise(model.readout(x), p["norm"])

    return Policy(policy.name + "-dense", init, step, policy.stride), {**params, "dense": w}


def _unroll_factor(text: str) -> int | bool:
    """``lax.scan``'s unroll from the command line: a positive integer, or ``all`` (``True``)."""
    if text == "all":
        return True
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"takes positive integers or 'all', got {text!r}")
    return int(text)


def _main(argv: list[str] | None) -> int:
    p = parser("bench.latency")
    p.add_argument("--batch", type=int, nargs="+", default=None)
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--dense", action="store_true", help="also time a dense matmul reservoir (slow on CPU)")
    p.add_argument("--unroll", nargs="+", type=_unroll_factor, default=[1],
                   help="scan unroll factors to time (ints or 'all')")
    p.add_argument("--quick", action="store_true", help="batch 1, 10 repeats, Bernoulli only")
    args = p.parse_args(argv)
    unrolls = args.unroll
    batches = args.batch or ([1] if args.quick else [1, 1024])
    repeats = args.repeats or (10 if args.quick else 50)
    topologies = ["bernoulli"] if args.quick else ["bernoulli", "fixed"]
    kernels = [reservoir.matvec_backend()] if args.quick else reservoir.runnable_backends()
    norm = Normaliser(jnp.zeros(2), jnp.ones(()))
    rows = []

    def time_it(model, label, pol, prm):
        for unroll in unrolls:
            draw = make_rollout(pol, n_queries(1000, pol.stride), noisy=False, unroll=unroll)
            u = "all" if unroll is True else str(unroll)
            for b in batches:
                ms = median_ms(draw, prm, jnp.zeros((b, 2)), repeats=repeats)
                rows.append((model, label, u, b, n_queries(1000, pol.stride), ms))
                print(f"{model:7s} {label:22s} unroll {u:>3s} batch {b:5d}: {ms:8.2f} ms", flush=True)

    for model in ("esl", "esn", "ff", "ff_ens"):
        for topo in (topologies if model in ("esl", "esn") else ["-"]):
            cfg = RunConfig(model=model, reservoir=ReservoirConfig(n_nodes=args.nodes,
                                                                   topology=topo if topo != "-" else "bernoulli"))
            pol, params, graphdef = init_policy(cfg, norm)
            if topo == "-":
                time_it(model, "-", pol, params)
                continue
            for kern in kernels:
                old = reservoir.set_matvec_backend(kern)
                try:
                    time_it(model, f"{topo} ELL ({kern})", pol, params)
                finally:
                    reservoir.set_matvec_backend(old)
            if args.dense and topo == "bernoulli":
                time_it(model, "dense matmul", *dense_policy(pol, params, graphdef))
    print(f"\n| model | reservoir (kernel) | unroll | batch | queries | ms per drawing ({device_name()}) |\n"
          "|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]} | {r[5]:.2f} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)  # a user error (e.g. --nodes -5): one line, exit 2


if __name__ == "__main__":
    raise SystemExit(main())
