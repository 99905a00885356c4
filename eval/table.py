"""Table 1 of the paper (S, C, L x models: Fréchet, latency) from run directories, plus plots.

    python -m eval.table --runs runs/* [--out docs/figures] [--per-shape]

Groups ``metrics.json`` by (model, shape), prints mean ± std over seeds beside the paper's
numbers (``--per-shape``: one row per shape found, any number of shapes, with a mean row and
how often each model is the best), and writes overlay (demo vs prediction, area between),
noise-robustness, jerk and DTW-velocity PNGs into ``--out`` (:mod:`esl_mjx.report.table1`).
A damaged run file is one error line naming it (exit 2), and nothing is written.
"""

from __future__ import annotations

import sys

from esl_mjx.report.table1 import table1_report
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.table")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out", default="docs/figures")
    p.add_argument("--per-shape", action="store_true", help="one row per shape (e.g. all 30) instead of Table 1")
    args = p.parse_args(argv)
    text, written = table1_report(args.runs, args.out, per_shape=args.per_shape)
    print(text)
    for f in written:
        print(f"wrote {f}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
