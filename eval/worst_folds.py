"""Draw each model's worst held-out fold beside its demo, one PNG.

    python -m eval.worst_folds --runs DIR... --out docs/figures/worst_folds.png

Each DIR is a single-fold held-out run (``train.lasa --protocol heldout --fold K``); see
:mod:`esl_mjx.report.worst_folds`.
"""

from __future__ import annotations

import argparse

from esl_mjx.report.worst_folds import plot_worst_folds, read_fold_runs
from esl_mjx.run.cli import run_cli


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.worst_folds", description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    runs = read_fold_runs(a.runs)  # every file checked before anything is drawn
    for r in runs:
        print(f"{r['model']:7s} {r['shape']:8s} fold {r['fold']} seed {r['seed']}: Fréchet {r['frechet']:.3f}")
    print(f"wrote {plot_worst_folds(runs, a.out)}")


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
