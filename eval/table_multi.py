"""The paper's Table 2 beside ours, the all-30 and held-out numbers, and overlay grids.

    python -m eval.table_multi --runs DIR [--out docs/results_multitask.md] [--figures docs/multitask]

Reads every ``DIR/<shapes>_<model>_s<seed>/metrics.json`` written by
:mod:`train.lasa_multi` (or :mod:`train.lasa_multi_sweep`), prints Table 2 and, with
``--out``, writes the Markdown report and one PNG overlay grid per (shape set, model):
each character's seven demos (grey) under the model's closed-loop drawings (colour).
The tables and the report are :mod:`esl_mjx.report.multitask_table`.
"""

from __future__ import annotations

import argparse

from esl_mjx.report.multitask_table import load_runs, table2_text, write_report
from esl_mjx.run.cli import run_cli

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.table_multi", description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/multi")
    p.add_argument("--out", default=None, help="write the Markdown report here (e.g. docs/results_multitask.md)")
    p.add_argument("--figures", default="docs/multitask", help="folder of the overlay PNGs")
    a = p.parse_args(argv)
    print(table2_text(load_runs(a.runs)))
    if a.out:
        write_report(a.runs, a.out, a.figures)
        print(f"wrote {a.out} and overlays under {a.figures}")


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
