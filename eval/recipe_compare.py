"""A multi-task ESL recipe variant against the default on the same held-out folds.

    python -m eval.recipe_compare --default FILE... --variant FILE... [--model esl]

``FILE``: ``eval.table_multi --gather`` records (``FILE:esl`` keeps only that model's runs). Prints
one row per fold both hold and the mean (:mod:`esl_mjx.report.recipe_comparison`).
"""

from __future__ import annotations

import argparse

from esl_mjx.report.multitask_protocols import read_gathered
from esl_mjx.report.recipe_comparison import comparison_text
from esl_mjx.run.cli import run_cli

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.recipe_compare", description=__doc__.splitlines()[0])
    p.add_argument("--default", nargs="+", required=True, help="gathered records of the default recipe")
    p.add_argument("--variant", nargs="+", required=True, help="gathered records of the variant")
    p.add_argument("--model", default="esl")
    a = p.parse_args(argv)
    print(comparison_text(read_gathered(a.default), read_gathered(a.variant), a.model))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
