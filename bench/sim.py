"""Writer throughput: bare ``mjx.step`` vs our full control step, env-steps/s vs batch.

``python -m bench.sim [--model-xml PATH] [--batches 1,64,1024,4096,16384] [--steps 20] [--quick]``

One env-step is one control step (one LASA point) for both columns, so the ratio is the cost of
what we add on top of the physics (:func:`esl_mjx.sim.benchmarks.writer_throughput`: ``bare`` is
``substeps`` x ``mjx.step`` with a fixed control; ``full`` is ``Writer.step``, IK + joint noise +
the same physics + the pen-tip kinematics). ``--model-xml`` (or ``$ESL_MJX_WRITER_XML``) loads a
stripped standalone writer XML (``robots.write_stripped_xml``), for machines without Menagerie.
"""

from __future__ import annotations

import sys

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import add_model_xml, parse_floats, parse_ints, parser, run_cli

__all__ = ["main"]


def _args(argv):
    p = parser("bench.sim", __doc__)
    add_model_xml(p)
    p.add_argument("--batches", default="1,64,1024,4096,16384")
    p.add_argument("--steps", type=int, default=20, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--noise", type=float, default=0.005, help="joint-position noise sigma (rad)")
    p.add_argument("--quick", action="store_true", help="CPU-sized: batches 1,64 and 10 steps")
    return p.parse_args(argv)


def _check(args) -> list[int]:
    batches = parse_ints(args.batches, "--batches", lo=1)
    parse_floats(str(args.noise), "--noise")
    for flag, v in (("--steps", args.steps), ("--repeats", args.repeats)):
        if v < 1:
            raise InvalidConfigError(f"{flag} must be >= 1, got {v}")
    return batches


def _main(argv: list[str] | None = None) -> None:
    args = _args(argv)
    checked = _check(args)  # before any compute
    import esl_mjx  # noqa: F401  (XLA CPU flag before JAX starts)
    import jax

    from esl_mjx.sim import writer
    from esl_mjx.sim.benchmarks import writer_throughput

    batches, steps = ([1, 64], 10) if args.quick else (checked, args.steps)
    env = writer.build_writer(args.model_xml)
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')}; jax {jax.__version__}; "
          f"substeps {env.config.substeps} x {env.config.timestep * 1e3:g} ms; ik_iterations "
          f"{env.config.ik_iterations}; {steps} control steps per call")
    print(f"{'batch':>7} {'bare env-steps/s':>18} {'full env-steps/s':>18} {'full/bare':>10}")
    for r in writer_throughput(env, batches, steps, args.repeats, args.noise):
        print(f"{r['batch']:>7} {r['bare']:>18,.0f} {r['full']:>18,.0f} {r['full'] / r['bare']:>10.2f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
