"""The native kernel on batches of states, and the CPU training steps it carries, in one process.

    python -m bench.native_batched [--batches 1 16 70 1024] [--steps 5]     # one JSON line
    python -m bench.native_batched --show docs/data/benchmarks/native_batched_kernel.json

Measures the checkout it runs from (run it in two checkouts, alternately, to compare kernels):

* ``matvec_ms``: 21 dependent steps ``x <- tanh(W x + 1)`` (:mod:`bench.matvec`'s scan) at each batch,
  the paper's Bernoulli reservoir, ``ESL_MATVEC=native``; median of 20.
* ``multitask_step_s``: one step of the default multi-task ESL (:mod:`train.configs.multitask`, the
  paper's 10 letters, all 7 demos of each: 70 sequences of 21 windows), median of ``--steps``.
* ``lasa_step_s``: one single-task ESL step (:mod:`bench.train_step`, S, teacher forcing).

``--show F`` prints the table of a kept record (rounds of both checkouts, :func:`show`).
"""

from __future__ import annotations

import json
import os
import statistics

import esl_mjx  # noqa: F401  (XLA CPU flag)
from bench.records import print_kept
from esl_mjx.run.cli import parser, run_cli

__all__ = ["measure", "show", "main"]


def measure(batches: list[int], steps: int) -> dict:
    """The three measurements of the module docstring, for the kernel of this checkout."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from bench.matvec import _fresh_scan
    from bench.train_step import time_step
    from esl_mjx.data import lasa
    from esl_mjx.learn.evaluation import median_ms
    from esl_mjx.learn.training import init_train_state
    from esl_mjx.models import reservoir
    from esl_mjx.multitask import model as mt
    from esl_mjx.multitask import training as mtt
    from esl_mjx.multitask.pipeline import chosen_config
    from train.configs import get_config
    from train.configs.multitask import default_config

    reservoir.set_matvec_backend("native")
    res = reservoir.build_reservoir(0, 5000, 0.01, spectral_radius=0.9, leak=0.25, topology="bernoulli")
    run = _fresh_scan()
    matvec = {}
    for b in batches:
        x = jnp.full((b, 5000), 0.1, jnp.float32)
        matvec[str(b)] = median_ms(run, x, res.w, repeats=20)

    cfg = chosen_config(default_config("esl", "paper", 0), {"ridge": 1.0})
    data = mtt.prepare_data(cfg)
    graphdef, trainable, fixed = mt.init_multitask(cfg)
    step = jax.jit(mtt.make_train_step(graphdef, cfg))
    box = [init_train_state(cfg.run, trainable)]

    def one():
        box[0], loss = step(box[0], fixed, data.inputs, data.targets, data.images)
        return loss

    multitask_s = 1e-3 * median_ms(one, repeats=steps)
    base = get_config("esl", lasa.load("S").name, 0)
    base = dataclasses.replace(base, data=dataclasses.replace(base.data, window_stride=48, n_windows=21))
    lasa_s = time_step(base, ["native"], steps)[0]["step_s"]
    return {"matvec_ms": matvec, "multitask_step_s": multitask_s, "multitask_batch": list(data.inputs.shape[:3]),
            "lasa_step_s": lasa_s}


def show(path: str) -> str:
    """The table of a kept record: per round and checkout, each measurement; then new ÷ old per round."""
    r = json.load(open(path))
    rounds = r["rounds"]
    batches = list(rounds[0]["old"]["matvec_ms"])
    head = ([f"matvec b{b} (ms / 21 steps)" for b in batches]
            + ["multi-task step (s)", "LASA step (ms)", "`esl` fit (s)", "load before → after"])
    lines = ["| round | kernel | " + " | ".join(head) + " |", "|---|---|" + "---|" * len(head)]
    for i, rd in enumerate(rounds, 1):
        for k in ("old", "new"):
            m = rd[k]
            cells = [f"{m['matvec_ms'][b]:.2f}" for b in batches] + [
                f"{m['multitask_step_s']:.3f}", f"{1e3 * m['lasa_step_s']:.1f}", f"{m['fit']['wall_s']:.1f}",
                f"{m['load_before']:.2f} → {m['load_after']:.2f}"]
            lines.append(f"| {i} | {k} | " + " | ".join(cells) + " |")
    ratio = {f"matvec b{b}": [rd["new"]["matvec_ms"][b] / rd["old"]["matvec_ms"][b] for rd in rounds] for b in batches}
    ratio["multi-task step"] = [rd["new"]["multitask_step_s"] / rd["old"]["multitask_step_s"] for rd in rounds]
    ratio["LASA step"] = [rd["new"]["lasa_step_s"] / rd["old"]["lasa_step_s"] for rd in rounds]
    ratio["`esl` fit"] = [rd["new"]["fit"]["wall_s"] / rd["old"]["fit"]["wall_s"] for rd in rounds]
    lines += ["", "| new ÷ old, same round | " + " | ".join(f"round {i}" for i in range(1, len(rounds) + 1))
              + " | median |", "|---|" + "---|" * (len(rounds) + 1)]
    for name, v in ratio.items():
        lines.append(f"| {name} | " + " | ".join(f"{x:.2f}" for x in v) + f" | {statistics.median(v):.2f} |")
    return "\n".join(lines)


def _main(argv=None) -> None:
    p = parser("bench.native_batched", __doc__)
    p.add_argument("--batches", type=int, nargs="+", default=[1, 16, 70, 1024])
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--show", default=None, metavar="F", help="print the table of a kept record")
    a = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    if print_kept(a.show, show):
        return
    if a.steps < 1 or any(b < 1 for b in a.batches):
        raise InvalidConfigError(f"--steps {a.steps} and --batches {a.batches} must be >= 1")
    load = os.getloadavg()[0]
    out = measure(a.batches, a.steps)
    print(json.dumps({**out, "load_before": load, "load_after": os.getloadavg()[0]}), flush=True)


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
