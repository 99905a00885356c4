"""The measurements of ``bench.sim_throughput``: the grid of batch, drawn points and writer knobs, the policy
whose gradient is timed, each row of the grid measured in turn, and (``--accuracy``) each writer setting's
pen traces against the default writer's. What each field means: the module docstring of ``bench.sim_throughput``."""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator

from bench.records import attempt
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parse_ints, parse_onoff

__all__ = ["DRAWING", "KNOBS", "grid", "policy_config", "measure", "agreement"]

DRAWING = 1000  # points of every LASA demo
KNOBS = ("batch", "points", "remat", "ik_iterations", "timestep", "unroll")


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
                points=parse_ints(args.points, "--points", lo=2, hi=DRAWING), remat=parse_onoff(args.remat, "--remat"),
                ik_iterations=parse_ints(args.ik_iterations, "--ik-iterations", lo=1),
                timestep=_timesteps(args.timesteps), unroll=parse_onoff(args.unroll, "--unroll"))
    if args.steps < 1 or (args.n_nodes is not None and args.n_nodes < 2):
        raise InvalidConfigError(f"need --steps >= 1 and --n-nodes >= 2, got {args.steps}, {args.n_nodes}")
    return [dict(zip(KNOBS, combo)) for combo in itertools.product(*axes.values())]


def policy_config(n_nodes: int | None = None):
    """The ESL of the S (``train.configs``), with ``n_nodes`` reservoir nodes if given (default: the paper's 5000)."""
    import dataclasses

    from train.configs import get_config

    cfg = get_config("esl", "Sshape", 0)
    if n_nodes:
        cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, n_nodes=n_nodes))
    if cfg.reservoir.n_nodes < 1000:  # 1 % connectivity leaves a small reservoir nilpotent: the tests' 10 %
        dense = max(cfg.reservoir.connectivity, 0.1)
        cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, connectivity=dense))
    return cfg


def measure(rows: list[dict], cfg, steps: int, model_xml: str | None = None, compile_only: bool = False,
            compiler_options: dict | None = None) -> Iterator[dict]:
    """Each row of :func:`grid` with its :func:`esl_mjx.sim.benchmarks.grad_step` timing of ``cfg``'s policy, as
    it is measured. A row that fails (out of memory, say) has NaN times and ``peak_gb`` ``"failed: <error>"``,
    and the rest still run. ``xla``: the CUDA-graph (command buffer) settings of ``XLA_FLAGS``."""
    from esl_mjx.sim.benchmarks import grad_step
    from esl_mjx.sim.writer import build_writer

    xla = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "command_buffer" in f)
    for r in rows:
        writer = build_writer(model_xml, ik_iterations=r["ik_iterations"], timestep=r["timestep"], unroll=r["unroll"])
        m, e = attempt(lambda: grad_step(cfg, r["batch"], r["points"], steps, r["remat"], writer,
                                         segments=r["points"] < DRAWING, compile_only=compile_only,
                                         compiler_options=compiler_options), str(r))
        if e is not None:
            m = dict(step_s=float("nan"), arm_steps_per_s=float("nan"), peak_gb=f"failed: {type(e).__name__}")
        yield dict(r, **{k: v for k, v in m.items() if k not in r}, xla=xla, n_nodes=cfg.reservoir.n_nodes,
                   compile_only=compile_only)


def agreement(rows: list[dict], model_xml: str | None = None) -> Iterator[dict]:
    """Each distinct writer setting of ``rows`` against the default writer, replaying the S demos without noise
    (:func:`esl_mjx.sim.benchmarks.writer_agreement`), as each is measured; the default writer is built at the
    call (a bad ``model_xml`` is refused before any output)."""
    from esl_mjx.data import lasa
    from esl_mjx.sim.benchmarks import writer_agreement
    from esl_mjx.sim.writer import build_writer

    demos = lasa.load("S").pos[:, : max(r["points"] for r in rows)]  # (7, T, 2)
    base = build_writer(model_xml)
    settings = sorted({(r["ik_iterations"], r["timestep"], r["unroll"]) for r in rows})
    return (dict(ik_iterations=k, timestep=ts, unroll=u, points=demos.shape[1],
                 **writer_agreement(base, build_writer(model_xml, ik_iterations=k, timestep=ts, unroll=u), demos))
            for k, ts, u in settings)
