"""Benchmark: one end-to-end gradient step (MJX + IK + 5000-node ESL) over a whole drawing.

    python -m bench.sim_grad [--batch 64] [--points 1000] [--steps 3] [--model-xml PATH] [--remat both|on|off]
                             [--unroll] [--quick]

Times ``jit(train_step)`` of :mod:`esl_mjx.sim.training` (compile reported apart) with
and without ``jax.checkpoint`` per policy query, and reports peak device memory from
``jax.devices()[0].memory_stats()`` (``n/a`` on CPU, which has none). The peak is the
process high-water mark, so the ``on`` (smaller) configuration runs first. Goal on one
H100: <= 2 s per step and <= 40 GB at batch 64, 1000 points. ``--unroll``: the writer's IK
iterations and physics substeps as straight-line code (``WriterConfig.unroll``). ``--quick``:
CPU-sized (batch 2, 97 points, 1 step, remat on; the compile alone takes minutes on 2 cores).
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)

__all__ = ["bench", "main"]


def _peak_gb() -> str:
    import jax

    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return "n/a" if peak is None else f"{peak / 1e9:.2f}"


def bench(batch: int, points: int, steps: int, remat: bool, writer, shape: str = "Sshape",
          n_nodes: int | None = None) -> dict:
    """Seconds per gradient step (after compile) and peak memory for one configuration."""
    import dataclasses

    import jax

    from esl_mjx.data import lasa
    from esl_mjx.sim.data_parallel import make_mesh, replicate, shard_batch
    from esl_mjx.models.policy import init_policy
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.training import SimSetup, init_training_state, make_batch, train_step
    from esl_mjx.learn.training import make_optimizer
    from esl_mjx.data.windows import fit_normaliser
    from train.configs import get_config

    data = lasa.load(shape)
    cfg = get_config("esl", data.name, 0)
    if n_nodes:
        cfg = dataclasses.replace(cfg, n_nodes=n_nodes)
    policy, params, _ = init_policy(cfg, fit_normaliser(data.pos))
    tx = make_optimizer(cfg)
    setup = SimSetup(policy, writer, tx, sim_queries(points, policy.stride), remat)
    mesh = make_mesh()
    state = replicate(init_training_state(params["trainable"], tx, 0), mesh)
    shared = replicate({"fixed": params["fixed"], "norm": params["norm"]}, mesh)
    wparams = replicate(writer.params(qpos_noise=0.01), mesh)
    batch_ = shard_batch(make_batch(data.pos, batch, points, jax.random.key(0)), mesh)
    fn = jax.jit(train_step, static_argnames="setup")
    t0 = time.perf_counter()
    compiled = fn.lower(state, shared, wparams, batch_, setup=setup).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(steps + 1):  # first call: warm-up (allocation), not timed
        t = time.perf_counter()
        state, m = compiled(state, shared, wparams, batch_)
        jax.block_until_ready(m["loss"])
        times.append(time.perf_counter() - t)
    per = sum(times[1:]) / max(len(times) - 1, 1)
    arm_steps = batch * setup.queries * policy.stride
    return dict(remat=remat, batch=batch, points=points, compile_s=compile_s, step_s=per,
                arm_steps_per_s=arm_steps / per, peak_gb=_peak_gb(), loss=float(m["loss"]),
                device=jax.devices()[0].device_kind, n_devices=len(jax.devices()))


def main(argv=None) -> int:
    from esl_mjx.run.cli import run_cli

    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.sim_grad", description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--n-nodes", type=int, default=None, help="reservoir size (default: the paper's 5000)")
    p.add_argument("--remat", choices=("both", "on", "off"), default="both")
    p.add_argument("--model-xml", default=None)
    p.add_argument("--unroll", action="store_true", help="unroll the IK iterations and substeps of a control step")
    p.add_argument("--quick", action="store_true", help="batch 2, 97 points, 1 step, remat on")
    args = p.parse_args(argv)
    if args.quick:
        args.batch, args.points, args.steps, args.remat = 2, 97, 1, "on"
    from esl_mjx.errors import InvalidConfigError
    from train.sim_configs import build_writer

    for flag, v, lo in (("--batch", args.batch, 1), ("--points", args.points, 2), ("--steps", args.steps, 1),
                        ("--n-nodes", args.n_nodes, 2)):
        if v is not None and v < lo:
            raise InvalidConfigError(f"{flag} must be >= {lo}, got {v}")

    writer = build_writer(args.model_xml, unroll=args.unroll)
    rows = []
    for remat in {"both": (True, False), "on": (True,), "off": (False,)}[args.remat]:
        try:
            rows.append(bench(args.batch, args.points, args.steps, remat, writer, n_nodes=args.n_nodes))
            print(f"measured: {rows[-1]}", flush=True)  # survives a time limit that cuts the next one
        except Exception as e:  # e.g. RESOURCE_EXHAUSTED without remat: report, keep the table
            rows.append(dict(remat=remat, batch=args.batch, points=args.points, compile_s=float("nan"),
                             step_s=float("nan"), arm_steps_per_s=float("nan"), peak_gb=f"failed: {type(e).__name__}",
                             loss=float("nan"), device="?", n_devices=0))
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "command_buffer" in f) or "default"
    print(f"unroll {args.unroll}; XLA command buffers: {flags}")
    print("| jax.checkpoint | batch | points | compile s | s / step | arm-steps/s | peak GB | device |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {'on' if r['remat'] else 'off'} | {r['batch']} | {r['points']} | {r['compile_s']:.1f} | "
              f"{r['step_s']:.3f} | {r['arm_steps_per_s']:.3g} | {r['peak_gb']} | {r['device']} x{r['n_devices']} |")


if __name__ == "__main__":
    sys.exit(main())
