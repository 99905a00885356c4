"""Whole-drawing latency of every model: one compiled ``lax.scan`` per drawing (21 queries; 42 for FF+Ens).

    python -m bench.latency [--batch 1 1024] [--repeats 50] [--nodes 5000]

Prints a table: model x topology (sparse ELL bernoulli / fixed, dense) x batch, median ms.
Untrained weights: latency does not depend on the values. Runs on CPU or GPU (JAX 0.10-0.11).
"""

from __future__ import annotations

import argparse
import dataclasses

import esl_mjx  # noqa: F401
import jax
import jax.numpy as jnp

from esl_mjx import reservoir
from esl_mjx.evaluation import device_name, median_ms
from esl_mjx.policy import init_policy
from esl_mjx.rollout import make_rollout, n_queries
from esl_mjx.run_config import RunConfig
from esl_mjx.windows import Normaliser

__all__ = ["main"]


def _dense_policy_params(params):
    """Same model with the ELL reservoir replaced by a dense one: indices -> arange (N, N)."""
    fx = params["fixed"]
    dense = reservoir.ell_to_dense(reservoir.Ell(fx["indices"][...], fx["values"][...],
                                                 fx["t_indices"][...], fx["t_values"][...]))
    n = dense.shape[0]
    full = jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32), (n, n))
    new = jax.tree.map(lambda a: a, fx)
    new["indices"][...] = full
    new["values"][...] = dense
    new["t_indices"][...] = full
    new["t_values"][...] = dense.T
    return {**params, "fixed": new}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.latency")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 1024])
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--nodes", type=int, default=5000)
    p.add_argument("--dense", action="store_true", help="also time a dense reservoir (slow on CPU)")
    args = p.parse_args(argv)
    norm = Normaliser(jnp.zeros(2), jnp.ones(()))
    rows = []
    for model in ("esl", "esn", "ff", "ff_ens"):
        variants = ["fixed", "bernoulli"] if model in ("esl", "esn") else ["-"]
        for topo in variants:
            cfg = RunConfig(model=model, n_nodes=args.nodes, topology=topo if topo != "-" else "fixed")
            pol, params, _ = init_policy(cfg, norm)
            kinds = [("sparse", params)] + ([("dense", _dense_policy_params(params))] if args.dense and topo == "fixed" else [])
            for kind, prm in kinds:
                draw = make_rollout(pol, n_queries(1000, pol.stride), noisy=False)
                for b in args.batch:
                    ms = median_ms(draw, prm, jnp.zeros((b, 2)), repeats=args.repeats)
                    rows.append((model, topo if kind == "sparse" else "dense-as-ELL", b, n_queries(1000, pol.stride), ms))
                    print(f"{model:7s} {rows[-1][1]:9s} batch {b:5d}: {ms:8.2f} ms", flush=True)
    print(f"\n| model | reservoir | batch | queries | ms per drawing ({device_name()}) |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
