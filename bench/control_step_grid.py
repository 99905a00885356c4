"""The measurements of ``bench.control_step``: the writer variants, the grid of (variant, mode, batch), and
the record of each, measured in turn (what each field means: the module docstring of ``bench.control_step``)."""

from __future__ import annotations

from collections.abc import Iterator

from bench.records import attempt
from esl_mjx.errors import InvalidConfigError

__all__ = ["DRAWING", "VARIANTS", "plan", "measure"]

DRAWING = 1000  # points of every LASA demo
# name -> (writer overrides, jax.checkpoint per control step)
VARIANTS: dict[str, tuple[dict, bool]] = {
    "default": ({}, False),
    "stacked": ({"remat_substeps": False}, False),
    "unroll": ({"unroll": True}, False),
    "ik1": ({"ik_iterations": 1}, False),
    "dt5ms": ({"timestep": 0.005}, False),
    "remat": ({}, True),
    "mjx_step": ({"mjx_step": True}, False),
    "fast": ({"ik_iterations": 1, "timestep": 0.005}, False),  # ik1 and dt5ms together
    "fast_remat": ({"ik_iterations": 1, "timestep": 0.005}, True),
}


def plan(args) -> list[tuple[str, str, int]]:
    """``(variant, mode, batch)`` of every measurement, in order; bad values refused before any compute.
    ``args.variants``: None, ``"all"`` or comma-separated names (measured in that order).

    >>> from argparse import Namespace
    >>> plan(Namespace(batch=[64], variant_batch=1024, scan=20, repeats=5, noise=0.0, variants="remat,ik1"))
    [('default', 'fwd', 64), ('default', 'grad', 64), ('default', 'fwd', 1024), ('default', 'grad', 1024), ('remat', 'grad', 1024), ('ik1', 'fwd', 1024), ('ik1', 'grad', 1024)]
    """
    for flag, vals, lo, hi in (("--batch", args.batch, 1, None), ("--variant-batch", [args.variant_batch], 1, None),
                               ("--scan", [args.scan], 1, DRAWING - 1), ("--repeats", [args.repeats], 1, None)):
        for v in vals:
            if v < lo or (hi is not None and v > hi):
                raise InvalidConfigError(f"{flag} must be in [{lo}, {hi or 'inf'}), got {v}")
    if not (0 <= args.noise < float("inf")):
        raise InvalidConfigError(f"--noise must be finite and >= 0, got {args.noise}")
    rows = [("default", mode, b) for b in dict.fromkeys(args.batch) for mode in ("fwd", "grad")]
    if args.variants:
        others = [n for n in VARIANTS if n != "default"]
        names = others if args.variants == "all" else args.variants.split(",")
        for name in names:
            if name not in others:
                raise InvalidConfigError(f"--variants {args.variants!r}: {name!r} is none of all, {', '.join(others)}")
        vb = args.variant_batch
        if vb not in args.batch:  # the default beside them, in the same run
            rows += [("default", "fwd", vb), ("default", "grad", vb)]
        for name in dict.fromkeys(names):
            rows += [(name, mode, vb) for mode in (("grad",) if VARIANTS[name][1] else ("fwd", "grad"))]
    return rows


def measure(rows: list[tuple[str, str, int]], writers: dict, scan: int, repeats: int, noise: float,
            compiler_options: dict | None = None) -> Iterator[dict]:
    """The record of each ``(variant, mode, batch)`` of ``rows``, as it is measured: the writer's settings, the
    :func:`bench.timing.compiled_timing` of ``scan`` control steps (``fwd``: forward, ``grad``: with the
    gradient), ms per control step and arm-steps/s. A measurement that fails (out of memory, say) is its
    ``error`` instead, and the rest still run. ``writers``: variant name -> writer, ``"default"`` among them."""
    import jax

    from bench.timing import compiled_timing
    from esl_mjx.learn.evaluation import device_name
    from esl_mjx.sim import physics, writer as sim_writer
    from esl_mjx.sim.benchmarks import arm_batch, control_steps

    info = dict(device=device_name(), backend=jax.default_backend(), jax=jax.__version__)
    scopes = sim_writer.SCOPES + physics.SCOPES  # what the executed kernels are counted by
    params = {name: w.params(qpos_noise=noise) for name, w in writers.items()}
    arms = {}

    def timing(variant: str, mode: str, batch: int) -> dict:
        if batch not in arms:  # every variant starts from the default writer's reset (a reset uses none of their knobs)
            arms[batch] = arm_batch(writers["default"], params["default"], batch, scan)
        forward, grad = control_steps(writers[variant], VARIANTS[variant][1])
        return compiled_timing(forward if mode == "fwd" else grad, (params[variant], *arms[batch]), repeats,
                               compiler_options, scopes)

    for variant, mode, batch in rows:
        c = writers[variant].config
        rec = dict(variant=variant, mode=mode, batch=batch, scan=scan, repeats=repeats, ik_iterations=c.ik_iterations,
                   substeps=c.substeps, timestep=c.timestep, unroll=c.unroll, remat=VARIANTS[variant][1], noise=noise,
                   **info)
        m, e = attempt(lambda: timing(variant, mode, batch), f"{variant} {mode} batch {batch}")
        if e is None:
            rec.update(m, ms_per_step=1e3 * m["time_s"] / scan, arm_steps_per_s=batch * scan / m["time_s"])
        else:
            rec.update(error=f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
        yield rec
