"""Train and evaluate one model on one LASA shape.

    python -m train.lasa --model {esl,esn,ff,ff_ens} --shape S --seed 0 --workdir runs/esl_S_0 [--steps N]

Writes ``DIR/metrics.json`` and ``DIR/rollouts.npz``; rerunning resumes from the last
checkpoint. User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import EslMjxError
from esl_mjx.data.lasa import resolve_name
from esl_mjx.learn.config import MODELS

__all__ = ["main", "parse_args"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)


def parse_args(argv=None) -> argparse.Namespace:
    p = _Parser(prog="python -m train.lasa", description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--shape", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="gradient steps (default: the config's)")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        from esl_mjx.learn.pipeline import train_and_evaluate
        from train.configs import get_config

        cfg = get_config(args.model, resolve_name(args.shape), args.seed)
        if args.steps is not None:
            cfg = dataclasses.replace(cfg, steps=args.steps)
        m = train_and_evaluate(cfg, args.workdir, progress=not args.no_progress)
    except EslMjxError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{m['model']} {m['shape']} seed {m['seed']}: Fréchet {m['frechet_mean']:.3f}, "
          f"latency {m['latency_ms']:.2f} ms ({m['device']}), trained {m['train_seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
