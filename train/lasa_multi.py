"""Train and evaluate one multi-task model (paper, Table 2) on a list of LASA shapes.

    python -m train.lasa_multi --model {esl,esn,ff,ff_ens} --shapes {paper,all,S,C,...} \\
        --seed N --workdir DIR [--steps N] [--legacy-heldout] [--protocol {train,heldout}] [--fold K] \\
        [--refit-every N] [--val-demos N] [--bptt-lrs R ...]

``--protocol train`` (the paper's) trains on and scores all 7 demos of every shape; ``--protocol
heldout --fold K`` trains on the other 6 and scores demo K of every shape, no ``--fold`` runs all
7 folds (``DIR/folds/<k>``) and reports their mean. Writes (atomically) ``DIR/config.json``,
``DIR/metrics.json``, ``DIR/rollouts.npz`` (``pred_<shape>``, ``demo_<shape>`` of the scored demos;
with ``--legacy-heldout`` (train protocol) also ``heldout_pred_<shape>`` (1009, 2) of the legacy demo-6
model, whose character images show demo 6: no clean fold, off by default) and ``DIR/tb/``; training resumes from the newest checkpoint under
``DIR/checkpoints`` (legacy held-out model: ``DIR/checkpoints_heldout``); the choices made on the
training demos (ridge λ, BPTT rate and steps) in ``DIR/choices.json``. Configs are code
(``train/configs/multitask.py``); the CLI picks model, shapes, seed, steps, protocol and the ESL's
recipe knobs (refit, validation demos, peak rates).
"""

from __future__ import annotations

import sys

from esl_mjx.learn.config import MODELS
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.run.cli import parser, run_cli, writable_dir
from train.configs.multitask import default_config

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("train.lasa_multi", __doc__)
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--shapes", default="paper", help="'paper' (10 letters), 'all' (30) or names, comma-separated")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None,
                   help="training steps (default: the paper's 2010; ESL: at most 600, chosen on a validation demo; "
                        "ESL 0: its ridge warm start alone)")
    legacy = p.add_mutually_exclusive_group()
    legacy.add_argument("--legacy-heldout", action="store_true",
                   help="train protocol: also the legacy demo-6 model (its images show demo 6; off by default)")
    legacy.add_argument("--no-heldout", action="store_true", help="the default: no legacy demo-6 model")
    p.add_argument("--protocol", default="train", help="train (the paper's) or heldout (leave one demo out)")
    p.add_argument("--fold", type=int, default=None, help="held-out fold 0..6 (default: all 7)")
    p.add_argument("--refit-every", type=int, default=0,
                   help="ESL: refit its frozen linear path by ridge every N BPTT steps (default 0: never)")
    p.add_argument("--val-demos", type=int, default=1,
                   help="ESL: the BPTT recipe is chosen on the mean over the last N training demos, each held out "
                        "in turn (default 1)")
    p.add_argument("--bptt-lrs", type=float, nargs="+", default=None,
                   help="ESL: the peak rates the recipe tries (default: train/configs/multitask.py's BPTT_LRS)")
    a = p.parse_args(argv)
    cfg = default_config(a.model, a.shapes, a.seed, a.steps, heldout=a.legacy_heldout,  # validates first
                         protocol=a.protocol, fold=a.fold, refit_every=a.refit_every,
                         val_demos=a.val_demos, bptt_lrs=a.bptt_lrs)
    train_and_evaluate(cfg, writable_dir(a.workdir, "--workdir"))  # prints progress and the result line


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
