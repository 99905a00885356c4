"""Every multi-task run behind docs/results/multitask.md, one after another, resumably.

    python -m train.lasa_multi_sweep --runs DIR [--part paper|all|both] [--seeds 0,1,2] [--steps N]
        [--protocol train|heldout]

Runs ``DIR/<shapes>_<model>_s<seed>`` (:func:`esl_mjx.multitask.sweep.run_plan`, which says
which runs) with the configs of ``train/configs/multitask.py``. A finished run is skipped.
"""

from __future__ import annotations

import sys

from esl_mjx.errors import InvalidConfigError
from esl_mjx.multitask.sweep import run_plan
from esl_mjx.run.cli import parser, run_cli, writable_dir
from train.configs.multitask import default_config

__all__ = ["main"]


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise InvalidConfigError(f"--seeds must be comma-separated integers, got {text!r}") from None


def _main(argv: list[str] | None) -> None:
    p = parser("train.lasa_multi_sweep", __doc__)
    p.add_argument("--runs", required=True)
    p.add_argument("--part", default="both", choices=("paper", "all", "both"))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--protocol", default="train", choices=("train", "heldout"),
                   help="heldout: every run on the leave-one-demo-out protocol (7 folds), into *_heldout")
    a = p.parse_args(argv)
    seeds = _seeds(a.seeds)  # before the folder is made: a bad flag writes nothing
    runs = writable_dir(a.runs, "--runs")
    made = run_plan(runs, a.part, seeds, default_config, a.steps, protocol=a.protocol)
    print(f"{made} run(s) made under {runs}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
