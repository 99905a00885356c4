"""Summary of the LASA dataset: ``python -m eval.dataset --out DIR``.

Writes ``DIR/lasa_summary.json`` (per shape: demos, points, dt, bounding box) and
``DIR/lasa_shapes.png`` (all 30 shapes, 7 demos each, in a grid), both atomically, and
prints the table (:mod:`esl_mjx.report.dataset_summary`).
"""

from __future__ import annotations

import sys

from esl_mjx.report.dataset_summary import format_summary, write_summary
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _run(argv: list[str] | None) -> None:
    p = parser("eval.dataset", __doc__)
    p.add_argument("--out", required=True, help="output folder (created if missing)")
    args = p.parse_args(argv)
    summary, (json_path, png_path) = write_summary(args.out)
    print(format_summary(summary))
    print(f"wrote {json_path} and {png_path}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_run, argv)


if __name__ == "__main__":
    sys.exit(main())
