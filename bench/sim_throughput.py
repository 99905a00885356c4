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
import dataclasses
import itertools
import json
import math
import os
import sys
import traceback

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import add_compilation_cache, parse_floats, parse_ints, parser, run_cli, use_compilation_cache

__all__ = ["main", "grid", "markdown"]

DRAWING = 1000  # points of every LASA demo
KNOBS = ("batch", "points", "remat", "ik_iterations", "timestep", "unroll")


def _onoff(text: str, flag: str) -> list[bool]:
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words or any(w not in ("on", "off") for w in words):
        raise InvalidConfigError(f"{flag} takes a comma-separated list of on/off, got {text!r}")
    return [w == "on" for w in words]


def _timesteps(text: str) -> list[float]:
    vals = parse_floats(text, "--timesteps")
    for v in vals:  # the control step (0.01 s) must be a whole number of physics steps
        n = 0.01 / v if v > 0 else 0.0
        if not (v > 0 and n >= 1 and abs(n - round(n)) < 1e-6):
            raise InvalidConfigError(f"--timesteps value {v} must divide the 0.01 s control step")
    return vals


def grid(args) -> list[dict]:
    """The rows to measure (validated before any compute): every combination of the lists."""
    axes = dict(batch=parse_ints(args.batches, "--batches", lo=1),
                points=parse_ints(args.points, "--points", lo=2, hi=DRAWING), remat=_onoff(args.remat, "--remat"),
                ik_iterations=parse_ints(args.ik_iterations, "--ik-iterations", lo=1),
                timestep=_timesteps(args.timesteps), unroll=_onoff(args.unroll, "--unroll"))
    if args.steps < 1 or (args.n_nodes is not None and args.n_nodes < 2):
        raise InvalidConfigError(f"need --steps >= 1 and --n-nodes >= 2, got {args.steps}, {args.n_nodes}")
    return [dict(zip(KNOBS, combo)) for combo in itertools.product(*axes.values())]


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else v if isinstance(v, str) else "–" if math.isnan(v) else format(v, spec)


def markdown(rows: list[dict]) -> str:
    """The Markdown table of measured rows."""
    head = ("| batch | points | remat | IK it. | substeps | unroll | lower s | compile s | s / step | steps/s | "
            "arm-steps/s | peak GB | device |\n|" + "---|" * 13)
    lines = [head]
    for r in rows:
        sub = round(0.01 / r["timestep"])
        lines.append(
            f"| {r['batch']} | {r['points']} | {'on' if r['remat'] else 'off'} | {r['ik_iterations']} | {sub} | "
            f"{'on' if r['unroll'] else 'off'} | {_fmt(r.get('lower_s'), '.1f')} | {_fmt(r.get('compile_s'), '.1f')} | "
            f"{_fmt(r.get('step_s'), '.3f')} | {_fmt(1 / r['step_s'] if r.get('step_s') else None, '.3g')} | "
            f"{_fmt(r.get('arm_steps_per_s'), ',.0f')} | {_fmt(r.get('peak_gb'), '.2f')} | {r.get('device', '?')} "
            f"{r.get('xla', '')} |")
    return "\n".join(lines)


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
    p.add_argument("--model-xml", default=os.environ.get("ESL_MJX_WRITER_XML"), help="standalone writer XML")
    p.add_argument("--json", default=None, help="rows written here (atomically, after each)")
    p.add_argument("--compile-only", action="store_true", help="compile every row, time nothing")
    add_compilation_cache(p)
    p.add_argument("--table", nargs="+", default=None, metavar="JSON", help="print the table of earlier --json files")
    p.add_argument("--accuracy", action="store_true", help="instead of gradients: each knob setting's pen trace "
                   "vs the default writer's, replaying the S demos (max of --points points)")
    p.add_argument("--quick", action="store_true", help="batch 1, 13 points, 64 nodes, 1 step (CPU)")
    return p


def _table(paths: list[str]) -> None:
    from esl_mjx.run.run_dir import read_json

    from esl_mjx.errors import RunFileError

    files = [(path, read_json(path)) for path in paths]
    bad = [path for path, f in files if not isinstance(f.get("rows"), list)]
    if bad:
        raise RunFileError(f"{bad[0]} is not a bench.sim_throughput --json file (no 'rows' list)")
    rows = [r for _, f in files for r in f["rows"]]
    print(markdown(rows))


def _accuracy(rows: list[dict], model_xml, json_path) -> None:
    """Each distinct writer setting of ``rows`` against the default writer, on the S demos, no noise."""
    from esl_mjx.data import lasa
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.sim.benchmarks import writer_agreement
    from esl_mjx.sim.writer import build_writer

    demos = lasa.load("S").pos[:, : max(r["points"] for r in rows)]  # (7, T, 2)
    base = build_writer(model_xml)
    settings = sorted({(r["ik_iterations"], r["timestep"], r["unroll"]) for r in rows})
    out = []
    print("| IK it. | substeps | unroll | max Δpen | mean Δpen | max IK error mm |\n|---|---|---|---|---|---|")
    for k, ts, u in settings:
        other = build_writer(model_xml, ik_iterations=k, timestep=ts, unroll=u)
        a = writer_agreement(base, other, demos)
        out.append(dict(ik_iterations=k, timestep=ts, unroll=u, points=demos.shape[1], **a))
        print(f"| {k} | {round(0.01 / ts)} | {'on' if u else 'off'} | {a['max_pen_diff']:.3g} | "
              f"{a['mean_pen_diff']:.3g} | {1e3 * a['max_ik_error']:.3g} |", flush=True)
        if json_path:
            write_json(json_path, dict(agreement=out, demos="Sshape, 7 demos, noise 0", units="LASA"))


def _main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    if args.table:
        return _table(args.table)
    if args.quick:
        args.batches, args.points, args.n_nodes, args.steps = "1", "13", args.n_nodes or 64, 1
    rows = grid(args)  # every bad value refused here, before JAX starts
    if args.accuracy:
        return _accuracy(rows, args.model_xml, args.json)
    import jax

    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.sim.benchmarks import grad_step
    from esl_mjx.sim.data_parallel import check_batch, make_mesh
    from esl_mjx.sim.writer import build_writer
    from train.configs import get_config

    mesh = make_mesh()
    for r in rows:
        check_batch(r["batch"], mesh)  # a batch that does not split over the devices: refused before compute
    use_compilation_cache(args.compilation_cache, min_compile_secs=0.0)
    cfg = get_config("esl", "Sshape", 0)
    if args.n_nodes:
        cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, n_nodes=args.n_nodes))
    if cfg.reservoir.n_nodes < 1000:  # 1 % connectivity leaves a small reservoir nilpotent: the tests' 10 %
        dense = max(cfg.reservoir.connectivity, 0.1)
        cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, connectivity=dense))
    # --quick on a CPU: XLA's backend at -O0 (the same numbers; minutes less to compile, slower steps)
    fast = {"xla_backend_optimization_level": 0} if args.quick and jax.devices()[0].platform == "cpu" else None
    xla = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "command_buffer" in f)
    out = []
    for r in rows:
        writer = build_writer(args.model_xml, ik_iterations=r["ik_iterations"], timestep=r["timestep"],
                              unroll=r["unroll"])
        try:
            m = grad_step(cfg, r["batch"], r["points"], args.steps, r["remat"], writer,
                          segments=r["points"] < DRAWING, compile_only=args.compile_only, compiler_options=fast)
        except Exception as e:  # e.g. RESOURCE_EXHAUSTED: reported in the row, the others still run
            m = dict(step_s=float("nan"), arm_steps_per_s=float("nan"), peak_gb=f"failed: {type(e).__name__}")
            print(f"failed: {r}", file=sys.stderr, flush=True)
            traceback.print_exc()
        out.append(dict(r, **{k: v for k, v in m.items() if k not in r}, xla=xla, n_nodes=cfg.reservoir.n_nodes,
                        compile_only=args.compile_only))
        print("measured:", json.dumps(out[-1]), flush=True)  # survives a time limit that cuts the next row
        if args.json:
            write_json(args.json, dict(jax=jax.__version__, rows=out))
    print(markdown(out))
    if any(isinstance(r.get("peak_gb"), str) for r in out):
        sys.exit(1)  # a row failed (traceback above): the exit status says so to bench/gpu.sh


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
