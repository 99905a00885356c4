"""Print Table 1 on both protocols (held-out folds and the paper's) from sweep summaries.

    python -m eval.protocols docs/data/protocols/*.json [--shapes S,C,L]

Reads ``train.sweep``'s ``summary.json`` files (:mod:`esl_mjx.report.protocols`); prints Markdown.
"""

from __future__ import annotations

import argparse

from esl_mjx.data import lasa
from esl_mjx.report.protocols import format_protocol_table, format_warm_start_table, load_summaries, protocol_table
from esl_mjx.run.cli import run_cli


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.protocols", description=__doc__.splitlines()[0])
    p.add_argument("summaries", nargs="+", help="summary.json files of train.sweep")
    p.add_argument("--shapes", default="S,C,L")
    p.add_argument("--metric", default="frechet", help="frechet, final_distance, start_r2 or start_r5")
    p.add_argument("--warm-start", action="store_true", help="instead: each warm start vs its final model, held out")
    a = p.parse_args(argv)
    shapes = tuple(lasa.resolve_name(s.strip()) for s in a.shapes.split(",") if s.strip())
    runs = load_summaries(a.summaries)
    print(format_warm_start_table(runs, shapes) if a.warm_start else format_protocol_table(protocol_table(runs, a.metric), shapes))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
