"""Drive a suite task with a trained policy: closed loop on the *observed* pen, mink IK, CPU.

    python -m eval.policy --run runs/esl_s --shape S --noise 0.01 --out metrics.json

The run's policy is queried on the pen position the ``panda_write`` task observes, and its
waypoints are executed one per 10 ms control step through mink IK (:mod:`tasks.policy_runner`).
Prints the episode's metrics (Fréchet, DTW, mean reward, timings) on one line.
"""

from __future__ import annotations

import argparse
import sys

from esl_mjx.run.cli import parser, run_cli
from tasks.policy_runner import evaluate_run

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("eval.policy", __doc__)
    p.add_argument("--run", required=True, help="training run directory (checkpoint + config)")
    p.add_argument("--shape", default="Sshape", help="LASA shape (task) name or alias")
    p.add_argument("--noise", type=float, default=0.0, help="joint noise sigma (rad) on the position targets")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demo", type=int, default=0, help="reference demonstration 0..6")
    p.add_argument("--out", default=None, help="write the metrics as JSON here")
    return p


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    result = evaluate_run(args.run, args.shape, args.noise, args.seed, args.demo, out=args.out)
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items()))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
