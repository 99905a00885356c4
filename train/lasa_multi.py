"""Train and evaluate one multi-task model (paper, Table 2) on a list of LASA shapes.

    python -m train.lasa_multi --model {esl,esn,ff,ff_ens} --shapes {paper,all,S,C,...} \\
        --seed N --workdir DIR [--steps N] [--no-heldout]

Writes (atomically) ``DIR/config.json``, ``DIR/metrics.json``, ``DIR/rollouts.npz``
(``pred_<shape>`` (7, 1009, 2), ``demo_<shape>`` (7, 1000, 2), ``heldout_pred_<shape>``
(1009, 2)) and ``DIR/tb/``; training resumes from the newest checkpoint under
``DIR/checkpoints`` (held-out model: ``DIR/checkpoints_heldout``). Configs are code
(``train/configs/multitask.py``); the CLI only picks model, shapes, seed, steps.
"""

from __future__ import annotations

import argparse

from esl_mjx.learn.config import MODELS
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.run.cli import run_cli, writable_dir
from train.configs.multitask import default_config

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m train.lasa_multi", description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--shapes", default="paper", help="'paper' (10 letters), 'all' (30) or names, comma-separated")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="training steps (default: the paper's 2010; ESL: 0)")
    p.add_argument("--no-heldout", action="store_true", help="skip the leave-one-demo-out model")
    a = p.parse_args(argv)
    cfg = default_config(a.model, a.shapes, a.seed, a.steps, heldout=not a.no_heldout)  # validates first
    train_and_evaluate(cfg, writable_dir(a.workdir, "--workdir"))  # prints progress and the result line


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
