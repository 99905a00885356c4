"""Latency of one control step of the simulated writer, forward and forward + backward, against batch.

    python -m bench.control_step [--batch 64 256 1024 4096] [--variants [all|NAMES]] [--variant-batch 1024] [--scan 20]
        [--repeats 5] [--noise 0.01] [--model-xml PATH] [--out DIR] [--quick]
    python -m bench.control_step --show RECORDS.jsonl

One control step is :meth:`esl_mjx.sim.writer.Writer.step` (board target, ``ik_iterations`` DLS steps,
joint noise of ``--noise`` rad, ``substeps`` physics steps, the pen-tip kinematics; default writer: 2 IK
iterations, 5 substeps of 2 ms), ``jax.vmap`` over a batch of arms.
``fwd`` times a jitted ``lax.scan`` of ``--scan`` K control steps (one launch amortised over K steps);
``grad`` times ``jax.value_and_grad`` of the pens' mean squared distance to their waypoints w.r.t. the
K waypoints and the state's ``qpos``. Reported: ms per control step (median of ``--repeats`` calls, after
a warm-up call, / K), arm-steps/s (batch x K / median), tracing (``lower s``) and XLA compile
(``compile s``) apart, and the compiled program's HLO size (:func:`bench.hlo.hlo_size`: instructions and fusions,
on any backend a proxy for the kernels a GPU launches). The arms are reset once, outside the timed
region, on points of the LASA S demos (arm i: demo i mod 7, a start spread along the drawing); the
waypoints are the next K demo points (every variant starts from the default writer's reset: a reset
uses none of their knobs). ``--variants`` (all, or comma-separated names in the order to measure, the
default writer at the same batch always beside them): at ``--variant-batch`` arms, the writer with
``unroll=True``, ``ik_iterations=1``, ``timestep=0.005`` (2 substeps), ``mjx_step=True`` (the physics of
``mjx.step`` itself, MJX's generic kinematics inside: the reference of the default's straight-line
kinematics), ``remat_substeps=False`` (``stacked``: the substeps' internals stacked for the backward
pass instead of recomputed in it), ``fast`` (one IK iteration and 2 substeps of 5 ms together) and, for
``grad`` only (the forward is the same program), a ``jax.checkpoint`` per control step (``remat``;
``fast_remat`` with ``fast``'s writer). One JSON record per measurement
is appended to ``--out DIR/control_step.jsonl`` as it is measured (default ``$OUT`` if set, else
``runs/bench``); a Markdown table is printed at the end. A failed measurement (out of memory, say) is
kept with its error and the exit status is 1. ``--quick``: batch 2 and 4 (variants: 2), K = 3, one repeat,
where the command line does not say otherwise (CPU; on a CPU XLA's backend at -O0: minutes less compile,
slower steps, a smoke run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from bench.control_step_grid import VARIANTS, measure, plan
from bench.records import append_jsonl, cell, read_jsonl, table
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import add_model_xml, parser, run_cli, writable_dir

__all__ = ["FIELDS", "markdown", "main"]

FIELDS = ("variant", "mode", "batch", "scan", "repeats", "ik_iterations", "substeps", "timestep", "unroll", "remat",
          "noise", "lower_s", "compile_s", "time_s", "ms_per_step", "arm_steps_per_s", "hlo_instructions",
          "hlo_fusions", "device", "backend", "jax")
COLUMNS = ("variant", "mode", "batch", "K", "IK it.", "substeps", "lower s", "compile s", "ms / step", "arm-steps/s",
           "HLO instr.", "fusions", "kernels run / step", "loop it. / step", "device")
# what the command line leaves out, without and with --quick
SIZES = {False: dict(batch=[64, 256, 1024, 4096], variant_batch=1024, scan=20, repeats=5),
         True: dict(batch=[2, 4], variant_batch=2, scan=3, repeats=1)}


def _per_step(r: dict, key: str) -> float | None:
    """``r[key]`` per control step (records before the executed counts have none)."""
    return r[key] / r["scan"] if r.get(key) is not None else None


def markdown(records: list[dict]) -> str:
    """The Markdown table of ``records``."""
    return table(COLUMNS, ([r["variant"], r["mode"], r["batch"], r["scan"], r["ik_iterations"], r["substeps"],
                            cell(r.get("lower_s"), ".1f"), cell(r.get("compile_s"), ".1f"),
                            cell(r.get("ms_per_step"), ".3f"), cell(r.get("arm_steps_per_s"), ",.0f"),
                            cell(r.get("hlo_instructions"), "d"), cell(r.get("hlo_fusions"), "d"),
                            cell(_per_step(r, "hlo_kernels_run"), ".0f"), cell(_per_step(r, "hlo_loop_iterations"), ".1f"),
                            f"{r['device']}{' FAILED' if r.get('error') else ''}"] for r in records))


def _parser() -> argparse.ArgumentParser:
    p = parser("bench.control_step", __doc__)
    p.add_argument("--batch", type=int, nargs="+", default=None, help="arms, default writer (64 256 1024 4096)")
    p.add_argument("--variants", nargs="?", const="all", default=None,
                   help="also the writer variants at --variant-batch arms: all, or names in the order to measure")
    p.add_argument("--variant-batch", type=int, default=None, help="arms of the variants (1024)")
    p.add_argument("--scan", type=int, default=None, help="K control steps per timed call (20)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls, median (5)")
    p.add_argument("--noise", type=float, default=0.01, help="joint-position noise, rad")
    add_model_xml(p)
    p.add_argument("--out", default=os.environ.get("OUT") or "runs/bench", help="folder of control_step.jsonl")
    p.add_argument("--quick", action="store_true", help="CPU toy sizes: batch 2 4, variant batch 2, K = 3, one "
                   "repeat (where not given)")
    p.add_argument("--show", default=None, metavar="JSONL", help="print the table of kept records; measure nothing")
    return p


def _main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    if args.show:
        try:
            print(markdown(read_jsonl(args.show)))
        except (OSError, ValueError, KeyError) as e:
            raise InvalidConfigError(f"--show {args.show!r}: not a control_step.jsonl ({type(e).__name__}: {e})") from None
        return
    for name, v in SIZES[args.quick].items():
        if getattr(args, name) is None:
            setattr(args, name, v)
    rows = plan(args)
    from esl_mjx.sim.writer import build_writer

    writers = {name: build_writer(args.model_xml, **over) for name, (over, _) in VARIANTS.items()
               if any(r[0] == name for r in rows)}  # a bad --model-xml is refused here, before any output
    out = writable_dir(args.out, "--out") / "control_step.jsonl"
    from bench.timing import quick_compile_options

    records = []
    out.write_text("")  # this run's records only
    for rec in measure(rows, writers, args.scan, args.repeats, args.noise, quick_compile_options(args.quick)):
        records.append(rec)
        append_jsonl(out, rec)
        print("measured:", json.dumps({k: rec.get(k) for k in FIELDS + ("error",) if k in rec}), flush=True)
    print(f"records: {out}")
    print(markdown(records))
    if any("error" in r for r in records):
        sys.exit(1)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
