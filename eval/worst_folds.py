"""Draw each model's worst held-out fold beside its demo, one PNG.

    python -m eval.worst_folds --runs DIR... --out docs/figures/worst_folds.png

Each DIR is a single-fold held-out run (``train.lasa --protocol heldout --fold K``); see
:mod:`esl_mjx.report.worst_folds`.
"""

from __future__ import annotations

import sys

from esl_mjx.report.worst_folds import plot_worst_folds, read_fold_runs
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.worst_folds", __doc__)
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    runs = read_fold_runs(a.runs)  # every file checked before anything is drawn
    for r in runs:
        print(f"{r['model']:7s} {r['shape']:8s} fold {r['fold']} seed {r['seed']}: Fréchet {r['frechet']:.3f}")
    print(f"wrote {plot_worst_folds(runs, a.out)}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
