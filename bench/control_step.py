"""Latency of one control step of the simulated writer, forward and forward + backward, against batch.

    python -m bench.control_step [--batch 64 256 1024 4096] [--variants] [--variant-batch 1024] [--scan 20]
        [--repeats 5] [--noise 0.01] [--model-xml PATH] [--out DIR] [--quick]
    python -m bench.control_step --show RECORDS.jsonl

One control step is :meth:`esl_mjx.sim.writer.Writer.step` (board target, ``ik_iterations`` DLS steps,
joint noise of ``--noise`` rad, ``substeps`` physics steps, the pen-tip kinematics; default writer: 2 IK
iterations, 5 substeps of 2 ms), ``jax.vmap`` over a batch of arms.
``fwd`` times a jitted ``lax.scan`` of ``--scan`` K control steps (one launch amortised over K steps);
``grad`` times ``jax.value_and_grad`` of the pens' mean squared distance to their waypoints w.r.t. the
K waypoints and the state's ``qpos``. Reported: ms per control step (median of ``--repeats`` calls, after
a warm-up call, / K), arm-steps/s (batch x K / median), tracing (``lower s``) and XLA compile
(``compile s``) apart, and the compiled program's HLO size (:func:`hlo_size`: instructions and fusions,
on any backend a proxy for the kernels a GPU launches). The arms are reset once, outside the timed
region, on points of the LASA S demos (arm i: demo i mod 7, a start spread along the drawing); the
waypoints are the next K demo points (every variant starts from the default writer's reset: a reset
uses none of their knobs). ``--variants``: at ``--variant-batch`` arms, the writer with
``unroll=True``, ``ik_iterations=1``, ``timestep=0.005`` (2 substeps) and, for ``grad`` only (the forward
is the same program), a ``jax.checkpoint`` per control step (``remat``). One JSON record per measurement
is appended to ``--out DIR/control_step.jsonl`` as it is measured (default ``$OUT`` if set, else
``runs/bench``); a Markdown table is printed at the end. A failed measurement (out of memory, say) is
kept with its error and the exit status is 1. ``--quick``: batch 2 and 4 (variants: 2), K = 3, one repeat,
where the command line does not say otherwise (CPU; on a CPU XLA's backend at -O0: minutes less compile,
slower steps, a smoke run).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import re
import statistics
import sys
import time
import traceback

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parser, run_cli, writable_dir

__all__ = ["VARIANTS", "hlo_size", "control_steps", "arm_batch", "measure", "plan", "markdown", "main"]

DRAWING = 1000  # points of every LASA demo
# name -> (writer overrides, jax.checkpoint per control step)
VARIANTS: dict[str, tuple[dict, bool]] = {
    "default": ({}, False),
    "unroll": ({"unroll": True}, False),
    "ik1": ({"ik_iterations": 1}, False),
    "dt5ms": ({"timestep": 0.005}, False),
    "remat": ({}, True),
}
FIELDS = ("variant", "mode", "batch", "scan", "repeats", "ik_iterations", "substeps", "timestep", "unroll", "remat",
          "noise", "lower_s", "compile_s", "time_s", "ms_per_step", "arm_steps_per_s", "hlo_instructions",
          "hlo_fusions", "device", "backend", "jax")

_INSTRUCTION = re.compile(r"^\s+(?:ROOT\s+)?%?[\w.\-]+\s+=\s+(.*)$")


def _opcode(rhs: str) -> str:
    """The opcode of an HLO instruction's right-hand side ``shape opcode(operands), attributes``."""
    i = 0
    if rhs.startswith("("):  # a tuple shape: skip to its closing parenthesis
        depth = 0
        for i, ch in enumerate(rhs):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0:
                break
    i = rhs.index(" ", i)
    return rhs[i + 1:].split("(", 1)[0].strip()


def hlo_size(text: str) -> dict[str, int]:
    """HLO instructions (of every computation, fused ones included) and fusion instructions in the text
    of a compiled program (``jax.jit(f).lower(...).compile().as_text()``). A static size: a loop body
    counts once however many times it runs.

    >>> hlo_size('''HloModule m
    ...
    ... %fused_computation (p: f32[8]) -> f32[8] {
    ...   %p = f32[8]{0} parameter(0)
    ...   ROOT %s = f32[8]{0} sine(%p)
    ... }
    ...
    ... ENTRY %main (x: f32[8]) -> (f32[8], f32[8]) {
    ...   %x = f32[8]{0} parameter(0)
    ...   %fusion = f32[8]{0} fusion(%x), kind=kLoop, calls=%fused_computation
    ...   %sort = f32[8]{0} sort(%fusion), dimensions={0}
    ...   ROOT %t = (f32[8]{0}, f32[8]{0}) tuple(%fusion, %sort)
    ... }''')
    {'instructions': 6, 'fusions': 1}
    """
    ops = [_opcode(m.group(1)) for m in map(_INSTRUCTION.match, text.splitlines()) if m]
    return {"instructions": len(ops), "fusions": ops.count("fusion")}


def control_steps(writer, remat: bool = False):
    """``(forward, grad)``: K control steps of a batch of arms as one ``lax.scan`` (not jitted).

    ``forward(params, state, waypoints (K, B, 2)) -> (final state, pens (K, B, 2))``;
    ``grad(params, state, waypoints) -> (loss, (d loss / d waypoints, d loss / d state.data.qpos))`` with
    ``loss`` the pens' mean squared distance to their waypoints. ``remat``: each control step under
    ``jax.checkpoint`` (its internals recomputed in the backward pass instead of stored).
    """
    import jax
    import jax.numpy as jnp

    step = jax.vmap(writer.step, (None, 0, 0))

    def body(params, state, waypoint):
        state = step(params, state, waypoint)
        return state, state.pen

    body = jax.checkpoint(body) if remat else body

    def forward(params, state, waypoints):
        return jax.lax.scan(lambda s, wp: body(params, s, wp), state, waypoints)

    def loss(waypoints, qpos, params, state):
        _, pens = forward(params, state.replace(data=state.data.replace(qpos=qpos)), waypoints)
        return jnp.mean(jnp.sum((pens - waypoints) ** 2, axis=-1))

    def grad(params, state, waypoints):
        return jax.value_and_grad(loss, argnums=(0, 1))(waypoints, state.data.qpos, params, state)

    return forward, grad


def arm_batch(writer, params, batch: int, scan: int):
    """``(state, waypoints (K, B, 2))``: ``batch`` arms reset on points of the LASA S demos and the next
    ``scan`` points of each arm's demo. Arm i draws demo ``i mod 7`` from point ``97 (i div 7) mod (1000 - K)``."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from esl_mjx.data import lasa

    demos = lasa.load("S").pos  # (7, 1000, 2)
    arm = np.arange(batch)
    demo, start = arm % len(demos), (arm // len(demos) * 97) % (DRAWING - scan)
    points = demos[demo[:, None], start[:, None] + np.arange(scan + 1)].astype(np.float32)  # (B, K + 1, 2)
    n = -(-batch // RESET_CHUNK) * RESET_CHUNK  # padded with the first arms again
    idx = np.arange(n) % batch
    keys, starts = jax.random.split(jax.random.key(0), batch)[idx], jnp.asarray(points[idx, 0])
    chunks = [_reset(writer)(params, keys[i:i + RESET_CHUNK], starts[i:i + RESET_CHUNK]) for i in range(0, n, RESET_CHUNK)]
    state = jax.tree.map(lambda *c: jnp.concatenate(c)[:batch], *chunks)
    return state, jnp.asarray(points[:, 1:].transpose(1, 0, 2))


RESET_CHUNK = 64  # arms per reset call: one compiled reset serves every batch size (the arms are independent)


@functools.cache
def _reset(writer):
    import jax

    return jax.jit(jax.vmap(writer.reset, (None, 0, 0)))


def measure(fn, args: tuple, repeats: int, compiler_options: dict | None = None) -> dict:
    """Lower, compile and time ``jax.jit(fn)(*args)``: seconds of each, the median wall time of
    ``repeats`` calls after a warm-up call, and the compiled program's :func:`hlo_size`."""
    import jax

    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile(compiler_options)
    t2 = time.perf_counter()
    size = hlo_size(compiled.as_text())
    jax.block_until_ready(compiled(*args))  # warm-up: allocations, first-call work
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t)
    return dict(lower_s=t1 - t0, compile_s=t2 - t1, time_s=statistics.median(times), times_s=times,
                hlo_instructions=size["instructions"], hlo_fusions=size["fusions"])


def _fmt(v, spec: str) -> str:
    return "–" if v is None or (isinstance(v, float) and v != v) else format(v, spec)


def markdown(records: list[dict]) -> str:
    """The Markdown table of ``records``."""
    lines = ["| variant | mode | batch | K | IK it. | substeps | lower s | compile s | ms / step | arm-steps/s | "
             "HLO instr. | fusions | device |", "|" + "---|" * 13]
    for r in records:
        lines.append(
            f"| {r['variant']} | {r['mode']} | {r['batch']} | {r['scan']} | {r['ik_iterations']} | {r['substeps']} | "
            f"{_fmt(r.get('lower_s'), '.1f')} | {_fmt(r.get('compile_s'), '.1f')} | {_fmt(r.get('ms_per_step'), '.3f')} | "
            f"{_fmt(r.get('arm_steps_per_s'), ',.0f')} | {_fmt(r.get('hlo_instructions'), 'd')} | "
            f"{_fmt(r.get('hlo_fusions'), 'd')} | {r['device']}{' FAILED' if r.get('error') else ''} |")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = parser("bench.control_step", __doc__)
    p.add_argument("--batch", type=int, nargs="+", default=None, help="arms, default writer (64 256 1024 4096)")
    p.add_argument("--variants", action="store_true", help="also the writer variants, at --variant-batch arms")
    p.add_argument("--variant-batch", type=int, default=None, help="arms of the variants (1024)")
    p.add_argument("--scan", type=int, default=None, help="K control steps per timed call (20)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls, median (5)")
    p.add_argument("--noise", type=float, default=0.01, help="joint-position noise, rad")
    p.add_argument("--model-xml", default=os.environ.get("ESL_MJX_WRITER_XML"), help="standalone writer XML")
    p.add_argument("--out", default=os.environ.get("OUT") or "runs/bench", help="folder of control_step.jsonl")
    p.add_argument("--quick", action="store_true", help="CPU toy sizes: batch 2 4, variant batch 2, K = 3, one "
                   "repeat (where not given)")
    p.add_argument("--show", default=None, metavar="JSONL", help="print the table of kept records; measure nothing")
    return p


def plan(args) -> list[tuple[str, str, int]]:
    """``(variant, mode, batch)`` of every measurement, in order; bad values refused before any compute."""
    for flag, vals, lo, hi in (("--batch", args.batch, 1, None), ("--variant-batch", [args.variant_batch], 1, None),
                               ("--scan", [args.scan], 1, DRAWING - 1), ("--repeats", [args.repeats], 1, None)):
        for v in vals:
            if v < lo or (hi is not None and v > hi):
                raise InvalidConfigError(f"{flag} must be in [{lo}, {hi or 'inf'}), got {v}")
    if not (0 <= args.noise < float("inf")):
        raise InvalidConfigError(f"--noise must be finite and >= 0, got {args.noise}")
    rows = [("default", mode, b) for b in dict.fromkeys(args.batch) for mode in ("fwd", "grad")]
    if args.variants:
        vb = args.variant_batch
        if vb not in args.batch:
            rows += [("default", "fwd", vb), ("default", "grad", vb)]
        for name, (_, remat) in VARIANTS.items():
            if name != "default":
                rows += [(name, mode, vb) for mode in (("grad",) if remat else ("fwd", "grad"))]
    return rows


def _main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    if args.show:
        try:
            lines = pathlib.Path(args.show).read_text().splitlines()
            print(markdown([json.loads(line) for line in lines if line.strip()]))
        except (OSError, ValueError, KeyError) as e:
            raise InvalidConfigError(f"--show {args.show!r}: not a control_step.jsonl ({type(e).__name__}: {e})") from None
        return
    sizes = dict(batch=[2, 4], variant_batch=2, scan=3, repeats=1) if args.quick else \
        dict(batch=[64, 256, 1024, 4096], variant_batch=1024, scan=20, repeats=5)
    for name, v in sizes.items():  # what the command line leaves out
        if getattr(args, name) is None:
            setattr(args, name, v)
    rows = plan(args)
    from esl_mjx.sim.writer import build_writer

    writers = {name: build_writer(args.model_xml, **over) for name, (over, _) in VARIANTS.items()
               if any(r[0] == name for r in rows)}  # a bad --model-xml is refused here, before any output
    out = writable_dir(args.out, "--out") / "control_step.jsonl"

    import jax

    from esl_mjx.learn.evaluation import device_name

    fast = {"xla_backend_optimization_level": 0} if args.quick and jax.default_backend() == "cpu" else None
    info = dict(device=device_name(), backend=jax.default_backend(), jax=jax.__version__)
    params = {name: w.params(qpos_noise=args.noise) for name, w in writers.items()}
    records, arms, failed = [], {}, False
    out.write_text("")  # this run's records only
    for variant, mode, batch in rows:
        writer, remat = writers[variant], VARIANTS[variant][1]
        c = writer.config
        rec = dict(variant=variant, mode=mode, batch=batch, scan=args.scan, repeats=args.repeats,
                   ik_iterations=c.ik_iterations, substeps=c.substeps, timestep=c.timestep, unroll=c.unroll,
                   remat=remat, noise=args.noise, **info)
        try:
            if batch not in arms:  # every variant starts from the default writer's reset (a reset uses none of their knobs)
                arms[batch] = arm_batch(writers["default"], params["default"], batch, args.scan)
            forward, grad = control_steps(writer, remat)
            m = measure(forward if mode == "fwd" else grad, (params[variant], *arms[batch]), args.repeats, fast)
            rec.update(m, ms_per_step=1e3 * m["time_s"] / args.scan, arm_steps_per_s=batch * args.scan / m["time_s"])
        except Exception as e:  # e.g. RESOURCE_EXHAUSTED at a large batch: kept in the record, the rest still run
            failed = True
            rec.update(error=f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
            print(f"failed: {variant} {mode} batch {batch}", file=sys.stderr, flush=True)
            traceback.print_exc()
        records.append(rec)
        with open(out, "a") as f:  # one line per measurement, flushed: a time limit keeps the finished ones
            f.write(json.dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
        print("measured:", json.dumps({k: rec.get(k) for k in FIELDS + ("error",) if k in rec}), flush=True)
    print(f"records: {out}")
    print(markdown(records))
    if failed:
        sys.exit(1)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
