"""Benchmark: one end-to-end gradient step (MJX + IK + 5000-node ESL) over a whole drawing.

    python -m bench.sim_grad [--batch 64] [--points 1000] [--steps 3] [--model-xml PATH] [--remat both|on|off]
                             [--unroll] [--quick]

Times ``jit(train_step)`` of :mod:`esl_mjx.sim.training` (compile reported apart;
:func:`esl_mjx.sim.benchmarks.grad_step`) with and without ``jax.checkpoint`` per policy query,
and reports peak device memory (``n/a`` on CPU, which has none). The peak is the process
high-water mark, so the ``on`` (smaller) configuration runs first. Goal on one H100: <= 2 s per
step and <= 40 GB at batch 64, 1000 points. ``--unroll``: the writer's IK iterations and physics
substeps as straight-line code (``WriterConfig.unroll``). ``--quick``: CPU-sized (batch 2, 97
points, 1 step, remat on; the compile alone takes minutes on 2 cores). Prints a Markdown table.
"""

from __future__ import annotations

import dataclasses
import os
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _peak(r: dict) -> str:
    g = r["peak_gb"]
    return "n/a" if g is None else g if isinstance(g, str) else f"{g:.2f}"


def _main(argv=None) -> None:
    p = parser("bench.sim_grad", __doc__)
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
    for flag, v, lo in (("--batch", args.batch, 1), ("--points", args.points, 2), ("--steps", args.steps, 1),
                        ("--n-nodes", args.n_nodes, 2)):
        if v is not None and v < lo:
            raise InvalidConfigError(f"{flag} must be >= {lo}, got {v}")
    from esl_mjx.sim.benchmarks import grad_step
    from esl_mjx.sim.writer import build_writer
    from train.configs import get_config

    cfg = get_config("esl", "Sshape", 0)
    if args.n_nodes:
        cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, n_nodes=args.n_nodes))
    writer = build_writer(args.model_xml, unroll=args.unroll)
    rows = []
    for remat in {"both": (True, False), "on": (True,), "off": (False,)}[args.remat]:
        try:
            rows.append(grad_step(cfg, args.batch, args.points, args.steps, remat, writer))
            print(f"measured: {dict(rows[-1], peak_gb=_peak(rows[-1]))}", flush=True)  # survives a time limit that cuts the next one
        except Exception as e:  # e.g. RESOURCE_EXHAUSTED without remat: report, keep the table
            rows.append(dict(remat=remat, batch=args.batch, points=args.points, compile_s=float("nan"),
                             step_s=float("nan"), arm_steps_per_s=float("nan"), peak_gb=f"failed: {type(e).__name__}",
                             device="?", n_devices=0))
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "command_buffer" in f) or "default"
    print(f"unroll {args.unroll}; XLA command buffers: {flags}")
    print("| jax.checkpoint | batch | points | compile s | s / step | arm-steps/s | peak GB | device |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {'on' if r['remat'] else 'off'} | {r['batch']} | {r['points']} | {r['compile_s']:.1f} | "
              f"{r['step_s']:.3f} | {r['arm_steps_per_s']:.3g} | {_peak(r)} | {r['device']} x{r['n_devices']} |")


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
