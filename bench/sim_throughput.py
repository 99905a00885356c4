"""Gradient throughput of the end-to-end sim step: steps/s and arm-steps/s against batch, segment length, knobs.

    python -m bench.sim_throughput [--batches 64,256,1024,4096] [--points 49,241,1000] [--remat on,off]
        [--ik-iterations 2,1] [--timesteps 0.002,0.005] [--unroll off,on] [--steps 2] [--n-nodes N]
        [--model-xml PATH] [--json FILE] [--compile-only] [--compilation-cache DIR] [--quick]
    python -m bench.sim_throughput --table FILE.json...       # one Markdown table of earlier runs
    python -m bench.sim_throughput --accuracy --points 1000 --ik-iterations 2,1 --timesteps 0.002,0.005

Every combination of the lists is one row: ``jit(train_step)`` of :mod:`esl_mjx.sim.training` through
MJX + IK + the paper's 5000-node ESL (:func:`esl_mjx.sim.benchmarks.grad_step`), with tracing
(``lower s``) and XLA compile (``compile s``, tracing included) timed apart, seconds per step after a
warm-up call, steps/s, arm-steps of gradient per second (batch x drawn points / step time) and the
process's peak device memory (``n/a`` on a CPU; a high-water mark, so run one row per process to
attribute it). A drawing shorter than the demo (1000 points) is a random segment after a burn-in,
as ``train.sim --segments`` trains. The writer's knobs: ``ik_iterations`` DLS steps per control step,
``timestep`` (physics substeps = 0.01 s / timestep: 0.002 -> 5, 0.005 -> 2), ``unroll`` (the IK
iterations and substeps as straight-line code). The pen-board contact is off in the differentiable
writer, so the constraint solver has no rows and its iteration count does not enter. XLA's CUDA-graph
command buffers are an ``XLA_FLAGS`` setting (``bench/gpu.sh throughput``), reported in the device column. ``--accuracy`` measures
what a knob costs instead: its pen traces against the default writer's, replaying the S demos.

``--compile-only`` stops after each compile (to fill ``--compilation-cache`` from parallel processes
before timing them one by one: ``bench/gpu.sh throughput``). ``--json`` is rewritten atomically after every
row; a row that fails (out of memory, say) is kept with its error, its traceback goes to stderr, the
other rows still run and the exit status is 1. ``--quick``: CPU-sized (batch 1, 13 points, a 64-node reservoir, 1 step; on a CPU XLA's backend at
-O0, which cuts minutes of compile and slows the steps: a smoke run, not a measurement).
Goals on one H100: >= 50 k arm-steps/s, <= 1 s per step at batch 64 x 1000 points, <= 40 GB.
"""

from __future__ import annotations

import argparse
import json
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from bench.records import cell, read_rows, table
from bench.sim_throughput_grid import agreement, grid, measure, policy_config
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import add_compilation_cache, add_model_xml, parser, run_cli, use_compilation_cache

__all__ = ["markdown", "main"]

COLUMNS = ("batch", "points", "remat", "IK it.", "substeps", "unroll", "lower s", "compile s", "s / step", "steps/s",
           "arm-steps/s", "peak GB", "device")


def markdown(rows: list[dict]) -> str:
    """The Markdown table of measured rows."""
    return table(COLUMNS, ([r["batch"], r["points"], "on" if r["remat"] else "off", r["ik_iterations"],
                            round(0.01 / r["timestep"]), "on" if r["unroll"] else "off",
                            cell(r.get("lower_s"), ".1f", "n/a"), cell(r.get("compile_s"), ".1f", "n/a"),
                            cell(r.get("step_s"), ".3f", "n/a"),
                            cell(1 / r["step_s"] if r.get("step_s") else None, ".3g", "n/a"),
                            cell(r.get("arm_steps_per_s"), ",.0f", "n/a"), cell(r.get("peak_gb"), ".2f", "n/a"),
                            f"{r.get('device', '?')} {r.get('xla', '')}"] for r in rows))


def _parser() -> argparse.ArgumentParser:
    p = parser("bench.sim_throughput", __doc__)
    p.add_argument("--batches", default="64,256,1024,4096")
    p.add_argument("--points", default="49,241,1000", help="pen points per drawing (1000: the whole demo)")
    p.add_argument("--remat", default="on", help="on, off or on,off: jax.checkpoint per policy query")
    p.add_argument("--ik-iterations", default="2", help="DLS steps per control step (default config: 2)")
    p.add_argument("--timesteps", default="0.002", help="physics step(s) in s (default config: 0.002, 5 substeps)")
    p.add_argument("--unroll", default="off", help="on, off or off,on: IK iterations and substeps unrolled")
    p.add_argument("--steps", type=int, default=2, help="timed steps per row (after one warm-up step)")
    p.add_argument("--n-nodes", type=int, default=None, help="reservoir size (default: the paper's 5000)")
    add_model_xml(p)
    p.add_argument("--json", default=None, help="rows written here (atomically, after each)")
    p.add_argument("--compile-only", action="store_true", help="compile every row, time nothing")
    add_compilation_cache(p)
    p.add_argument("--table", nargs="+", default=None, metavar="JSON", help="print the table of earlier --json files")
    p.add_argument("--accuracy", action="store_true", help="instead of gradients: each knob setting's pen trace "
                   "vs the default writer's, replaying the S demos (max of --points points)")
    p.add_argument("--quick", action="store_true", help="batch 1, 13 points, 64 nodes, 1 step (CPU)")
    return p


def _accuracy(rows: list[dict], model_xml, json_path) -> None:
    """Each distinct writer setting of ``rows`` against the default writer, on the S demos, no noise."""
    out, each = [], agreement(rows, model_xml)
    print("| IK it. | substeps | unroll | max Δpen | mean Δpen | max IK error mm |\n|---|---|---|---|---|---|")
    for a in each:
        out.append(a)
        print(f"| {a['ik_iterations']} | {round(0.01 / a['timestep'])} | {'on' if a['unroll'] else 'off'} | "
              f"{a['max_pen_diff']:.3g} | {a['mean_pen_diff']:.3g} | {1e3 * a['max_ik_error']:.3g} |", flush=True)
        if json_path:
            write_json(json_path, dict(agreement=out, demos="Sshape, 7 demos, noise 0", units="LASA"))


def _main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    if args.table:
        print(markdown(read_rows(args.table, "bench.sim_throughput")))
        return
    if args.quick:
        args.batches, args.points, args.n_nodes, args.steps = "1", "13", args.n_nodes or 64, 1
    rows = grid(args)  # every bad value refused here, before JAX starts
    if args.accuracy:
        return _accuracy(rows, args.model_xml, args.json)
    import jax

    from bench.timing import quick_compile_options
    from esl_mjx.sim.data_parallel import check_batch, make_mesh

    mesh = make_mesh()
    for r in rows:
        check_batch(r["batch"], mesh)  # a batch that does not split over the devices: refused before compute
    use_compilation_cache(args.compilation_cache, min_compile_secs=0.0)
    out = []
    for row in measure(rows, policy_config(args.n_nodes), args.steps, args.model_xml, args.compile_only,
                       quick_compile_options(args.quick)):
        out.append(row)
        print("measured:", json.dumps(row), flush=True)  # survives a time limit that cuts the next row
        if args.json:
            write_json(args.json, dict(jax=jax.__version__, rows=out))
    print(markdown(out))
    if any(isinstance(r.get("peak_gb"), str) for r in out):
        sys.exit(1)  # a row failed (traceback above): the exit status says so to bench/gpu.sh


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
