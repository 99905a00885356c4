"""Train and evaluate one model on one LASA shape.

    python -m train.lasa --model {esl,esn,ff,ff_ens} --shape S --seed 0 --workdir runs/esl_S_0 [--steps N]
        [--protocol {train,heldout}] [--fold K] [--variant NAME]

``--protocol heldout`` leaves one demo out: ``--fold K`` trains on the other 6 and scores demo K,
no ``--fold`` runs all 7 folds (``DIR/folds/<k>``) and reports their mean. ``--variant`` takes a
named recipe of ``train/configs/variants.py`` (e.g. ``esl_cv``) instead of the model's default.

Writes the run layout of ``docs/run_layout.md`` (``config.json``, ``checkpoints/``, ``metrics.json``,
``rollouts.npz``) through :func:`esl_mjx.learn.pipeline.train_and_evaluate`; rerunning resumes from
the last checkpoint. User errors (a damaged run file included) exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.data.lasa import resolve_name
from esl_mjx.learn.config import MODELS
from esl_mjx.learn.pipeline import train_and_evaluate
from esl_mjx.run.cli import add_progress, parser, run_cli
from esl_mjx.errors import InvalidConfigError
from train.configs import get_config
from train.configs.variants import variant

__all__ = ["main", "parse_args"]


def parse_args(argv=None) -> argparse.Namespace:
    p = parser("train.lasa", __doc__, one_line_errors=True)
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--shape", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="gradient steps (default: the config's)")
    p.add_argument("--protocol", default="train", help="train (the paper's) or heldout (leave one demo out)")
    p.add_argument("--fold", type=int, default=None, help="held-out fold 0..6 (default: all 7)")
    p.add_argument("--variant", default=None, help="a recipe of train/configs/variants.py instead of --model's default")
    add_progress(p)
    return p.parse_args(argv)


def _main(argv: list[str] | None) -> None:
    args = parse_args(argv)
    shape = resolve_name(args.shape)
    cfg = get_config(args.model, shape, args.seed) if args.variant is None else variant(args.variant, shape, args.seed)
    if cfg.model != args.model:
        raise InvalidConfigError(f"--variant {args.variant!r} is a {cfg.model!r} recipe, not --model {args.model!r}")
    # validated here, before any file
    optimiser = cfg.optimiser if args.steps is None else dataclasses.replace(cfg.optimiser, steps=args.steps)
    cfg = dataclasses.replace(cfg, protocol=args.protocol, fold=args.fold, optimiser=optimiser)
    m = train_and_evaluate(cfg, args.workdir, progress=not args.no_progress)
    held = f" (folds {', '.join(f'{v:.2f}' for v in m['heldout_frechet_per_fold'])})" if cfg.protocol == "heldout" else ""
    print(f"{m['model']} {m['shape']} seed {m['seed']} {cfg.protocol}: Fréchet {m['frechet_mean']:.3f}{held}, "
          f"latency {m['latency_ms']:.2f} ms ({m['device']}), trained {m['train_seconds']:.0f} s")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
