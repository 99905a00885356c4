"""Prints the nested grid search (``train.grid --nested`` files) beside the table's fixed reservoir values.

    python -m eval.nested_grid docs/grid/nested_S.json docs/grid/nested_C.json docs/grid/nested_L.json

Per fold: the values chosen by leave-one-out inside the training demos and their held-out Fréchet,
beside ``esl_cv``'s fixed reservoir (S 0.95, α 0.75, input scale 2.0, λ chosen inside) on the same
fits (:mod:`esl_mjx.report.nested_grid`); then per shape the fold means.
"""

from __future__ import annotations

import sys

from esl_mjx.report.multitask_table import markdown_table
from esl_mjx.report.nested_grid import fold_rows, summary_rows
from esl_mjx.run.cli import parser, run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.nested_grid", __doc__)
    p.add_argument("files", nargs="+", help="JSON files of train.grid --nested")
    files = [read_json(f) for f in p.parse_args(argv).files]
    print(markdown_table(["shape", "seed", "fold", "chosen S / α / s / λ", "inner", "held out", "fixed: λ", "fixed: inner",
                          "fixed: held out"], [r for d in files for r in fold_rows(d)]))
    print()
    print(markdown_table(["shape", "seed", "folds", "nested held out (mean)", "fixed values held out (mean)",
                          "nested ÷ fixed", "nested lower"], summary_rows(files)))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
