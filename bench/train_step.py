"""One ESL training step on LASA (BPTT, AdamW), per reservoir matvec kernel, side by side.

    python -m bench.train_step [--shape Sshape] [--feedback teacher rollout] [--steps 10] [--quick]

The step of ``train.lasa`` (:func:`esl_mjx.learn.training.make_train_step`, jitted): all 7 demos of
the shape, 21 windows each, the paper's 5000-node reservoir; the forward product ``W x`` and
the backward ``W^T g`` both go through the kernel named in the row (``native``: the C++ FFI
kernel, ``host``: SciPy through ``pure_callback``, ``gather``: pure JAX). ``teacher`` is the
paper's teacher forcing; ``rollout`` feeds the model its own predictions (the gradient through
the whole drawing). Compile timed apart; median of ``--steps`` steps. Prints a table with each
kernel's ratio to the first one (native).
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp

from esl_mjx.data import lasa
from esl_mjx.models import reservoir
from esl_mjx.learn.evaluation import device_name
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.training import init_train_state, make_train_step
from esl_mjx.data.windows import fit_normaliser, normalise
from esl_mjx.run.cli import parser, run_cli
from train.configs import get_config

__all__ = ["time_step", "main"]


def time_step(cfg, kernels: list[str], steps: int) -> list[dict]:
    """Compile seconds and median seconds per step of ``cfg``'s train step, one dict per kernel.

    The model, data and windows are built once; each kernel gets its own trace and compile.
    """
    data = lasa.load(cfg.shape)
    norm = fit_normaliser(data.pos)
    win = cfg.windows(normalise(jnp.asarray(data.pos, jnp.float32), norm))
    _, params, graphdef = init_policy(cfg, norm)
    out = []
    for kernel in kernels:
        old = reservoir.set_matvec_backend(kernel)
        try:
            state = init_train_state(cfg, params["trainable"])
            step = jax.jit(make_train_step(graphdef, cfg))  # a fresh jit: traced with this kernel
            t0 = time.perf_counter()
            compiled = step.lower(state, params["fixed"], win.inputs, win.targets).compile()
            compile_s = time.perf_counter() - t0
        finally:
            reservoir.set_matvec_backend(old)
        times = []
        for _ in range(steps + 1):  # the first call allocates: not timed
            t0 = time.perf_counter()
            state, m = compiled(state, params["fixed"], win.inputs, win.targets)
            jax.block_until_ready(m["loss"])
            times.append(time.perf_counter() - t0)
        out.append(dict(kernel=kernel, compile_s=compile_s, step_s=statistics.median(times[1:]),
                        loss=float(m["loss"]), batch=tuple(win.inputs.shape[:2])))
    return out


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = parser("bench.train_step", __doc__)
    p.add_argument("--shape", default="Sshape")
    p.add_argument("--feedback", nargs="+", default=["teacher", "rollout"], choices=("teacher", "closed", "rollout"))
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--kernels", nargs="+", default=None,
                   help="default: every kernel that runs here (reservoir.runnable_backends)")
    p.add_argument("--quick", action="store_true", help="teacher forcing only, 3 steps")
    args = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    if args.steps < 1:
        raise InvalidConfigError(f"--steps must be >= 1, got {args.steps}")
    kernels = args.kernels or reservoir.runnable_backends()
    feedbacks = ["teacher"] if args.quick else args.feedback
    steps = 3 if args.quick else args.steps
    rows = []
    for fb in feedbacks:
        base = get_config("esl", lasa.load(args.shape).name, 0)
        base = dataclasses.replace(base, bptt=dataclasses.replace(base.bptt, feedback=fb),
                                   data=dataclasses.replace(base.data, window_stride=48, n_windows=21))
        for r in time_step(base, kernels, steps):
            rows.append((fb, r["kernel"], r))
            print(f"{fb:8s} {r['kernel']:7s} compile {r['compile_s']:6.1f} s  step {1e3 * r['step_s']:9.1f} ms",
                  flush=True)
    print(f"\n| feedback | kernel | demos x windows | compile s | ms / step ({device_name()}) | x {kernels[0]} |\n"
          "|---|---|---|---|---|---|")
    for fb, kernel, r in rows:
        ref = next((q for f, k, q in rows if f == fb and k == kernels[0]), r)
        print(f"| {fb} | {kernel} | {r['batch'][0]} x {r['batch'][1]} | {r['compile_s']:.1f} | "
              f"{1e3 * r['step_s']:.1f} | {r['step_s'] / ref['step_s']:.2f} |")


if __name__ == "__main__":
    raise SystemExit(main())
