"""Writer throughput: bare ``mjx.step`` vs our full control step, env-steps/s vs batch.

``python -m bench.sim [--model-xml PATH] [--batches 1,64,1024,4096,16384] [--steps 20] [--quick]``

One env-step is one control step (one LASA point) for both columns, so the ratio is
the cost of what we add on top of the physics:

- ``bare``: ``substeps`` x ``mjx.step`` with a fixed control (vmapped over the batch);
- ``full``: ``Writer.step``: LASA -> board target, ``ik_iterations`` DLS steps
  (kinematics + Jacobian + 7x7 solve each), joint noise, the same ``substeps`` x
  ``mjx.step``, and the pen-tip kinematics.

Each is a jitted ``lax.scan`` of ``--steps`` control steps, timed after a warm-up call,
best of ``--repeats``. ``--model-xml`` (or ``$ESL_MJX_WRITER_XML``) loads a stripped
standalone writer XML (``robots.write_stripped_xml``), for machines without Menagerie.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

__all__ = ["main"]


def _args(argv):
    p = argparse.ArgumentParser(prog="python -m bench.sim", description=__doc__.splitlines()[0])
    p.add_argument("--model-xml", default=os.environ.get("ESL_MJX_WRITER_XML"), help="standalone writer XML")
    p.add_argument("--batches", default="1,64,1024,4096,16384")
    p.add_argument("--steps", type=int, default=20, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--noise", type=float, default=0.005, help="joint-position noise sigma (rad)")
    p.add_argument("--quick", action="store_true", help="CPU-sized: batches 1,64 and 10 steps")
    return p.parse_args(argv)


def _time(fn, *args, repeats):
    import jax

    jax.block_until_ready(fn(*args))  # compile + warm up
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def _check(args) -> list[int]:
    from esl_mjx.errors import InvalidConfigError
    from esl_mjx.run.cli import parse_floats

    batches = parse_floats(args.batches, "--batches")
    if any(b < 1 or b != int(b) for b in batches):
        raise InvalidConfigError(f"--batches needs positive integers, got {args.batches!r}")
    parse_floats(str(args.noise), "--noise")
    for flag, v in (("--steps", args.steps), ("--repeats", args.repeats)):
        if v < 1:
            raise InvalidConfigError(f"{flag} must be >= 1, got {v}")
    return [int(b) for b in batches]


def main(argv: list[str] | None = None) -> int:
    from esl_mjx.run.cli import run_cli

    return run_cli(_main, argv)


def _main(argv: list[str] | None = None) -> None:
    args = _args(argv)
    checked = _check(args)  # before any compute
    import esl_mjx  # noqa: F401  (XLA CPU flag before JAX starts)
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    from esl_mjx.sim import writer

    batches = [1, 64] if args.quick else checked
    steps = 10 if args.quick else args.steps
    mj_model = mujoco.MjModel.from_xml_path(args.model_xml) if args.model_xml else None
    env = writer.Writer(writer.default_config(), mj_model=mj_model)
    params = env.params(qpos_noise=args.noise)
    sub = env.config.substeps
    t = jnp.arange(steps, dtype=jnp.float32)
    wps = 10.0 * jnp.stack([jnp.cos(t / 5), jnp.sin(t / 5)], -1)  # (steps, 2) a small circle

    @jax.jit
    def bare(m, d):  # d: (B,) batch of mjx.Data
        def ctrl_step(d, _):
            d, _ = jax.lax.scan(lambda d, _: (jax.vmap(mjx.step, (None, 0))(m, d), None), d, None, length=sub)
            return d, None

        return jax.lax.scan(ctrl_step, d, None, length=steps)[0].qpos

    @jax.jit
    def full(p, s):  # s: (B,) batch of WriterState
        step = jax.vmap(env.step, (None, 0, None))
        return jax.lax.scan(lambda s, wp: (step(p, s, wp), None), s, wps)[0].pen

    reset = jax.jit(jax.vmap(env.reset, (None, 0, None)))
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')}; jax {jax.__version__}; "
          f"substeps {sub} x {env.config.timestep * 1e3:g} ms; ik_iterations {env.config.ik_iterations}; "
          f"{steps} control steps per call")  # fmt: skip
    print(f"{'batch':>7} {'bare env-steps/s':>18} {'full env-steps/s':>18} {'full/bare':>10}")
    for b in batches:
        s = reset(params, jax.random.split(jax.random.key(0), b), jnp.zeros(2))
        tb = _time(bare, params.model, s.data, repeats=args.repeats)
        tf = _time(full, params, s, repeats=args.repeats)
        rb, rf = b * steps / tb, b * steps / tf
        print(f"{b:>7} {rb:>18,.0f} {rf:>18,.0f} {rf / rb:>10.2f}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
