"""Print Table 1 on both protocols (held-out folds and the paper's) from sweep summaries.

    python -m eval.protocols docs/data/protocols/*.json [--shapes S,C,L]
    python -m eval.protocols --per-shape --shapes all --variants esl_cv,esn_cv,ff,ff_ens SUMMARY.json...
    python -m eval.protocols --per-shape --protocol train --shapes all --variants esl,esn,ff,ff_ens SUMMARY.json...
    python -m eval.protocols --per-shape --shapes all --floor docs/data/heldout_floor.json --variants esl_cv,ff,shifted_mean SUMMARY.json...
    python -m eval.protocols --metric latency_ms docs/data/protocols/table1_train_cpu.json   # Table 1's latency
    python -m eval.protocols --paired inner_prior --shapes all --variants esl_cv,ff SUMMARY.json... TEMPLATES.json

A run in two summary files with different values is refused unless the one to keep is in a file given with
``--replace`` (read after the others). Reads ``train.sweep``'s ``summary.json`` files (:mod:`esl_mjx.report.protocols`); prints Markdown.
``--floor`` adds the no-model start predictors of ``studies.heldout_floor`` (``start_pair``,
``shifted_mean``, ``shifted_nearest``, and ``inner_prior``, the one of them chosen by inner folds) as
held-out columns that ``--variants`` can name, and counts the shapes where the ESL is at or below the
best of the three (chosen knowing the scores) and at or below ``inner_prior``.
"""

from __future__ import annotations

import sys

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.report.protocols import (format_paired, format_protocol_table, format_warm_start_runs,
                                     format_warm_start_table, load_summaries, paired_against, protocol_table)
from esl_mjx.report.shapes_table import format_shapes_table
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.protocols", __doc__)
    p.add_argument("summaries", nargs="+", help="summary.json files of train.sweep")
    p.add_argument("--replace", nargs="+", action="extend", default=[], metavar="SUMMARY",
                   help="summary files read last whose runs replace the same runs of SUMMARY files (re-runs)")
    p.add_argument("--shapes", default="S,C,L")
    p.add_argument("--metric", default="frechet",
                   help="frechet, final_distance, start_r2, start_r5, latency_ms, push_tail, push_end, push_frechet "
                        "(r 5 after the query at a quarter of the drawing) or push_*_half (at half of it)")
    p.add_argument("--warm-start", action="store_true", help="instead: each warm start vs its final model, held out")
    p.add_argument("--training-demos", action="store_true", help="with --warm-start: on the demos each run trained on")
    p.add_argument("--per-run", action="store_true", help="with --warm-start: one row per held-out run, both scores")
    p.add_argument("--per-shape", action="store_true", help="instead: one row per shape (held out), the bar counted")
    p.add_argument("--variants", default="esl_cv,esn_cv,ff,ff_ens", help="with --per-shape: the columns")
    p.add_argument("--esl", default="esl_cv", help="with --per-shape: the ESL recipe the bar is counted for")
    p.add_argument("--protocol", default="heldout", choices=("heldout", "train"), help="with --per-shape: which protocol")
    p.add_argument("--paired", default=None, metavar="REFERENCE",
                   help="instead: each of --variants minus REFERENCE (e.g. inner_prior), paired by shape, with a 95%% CI")
    p.add_argument("--floor", default=None, help="with --per-shape: studies.heldout_floor's JSON, its start predictors as columns")
    a = p.parse_args(argv)
    if (a.per_run or a.training_demos) and not a.warm_start:
        raise InvalidConfigError(f"{'--per-run' if a.per_run else '--training-demos'} needs --warm-start")
    if a.floor and not (a.per_shape or a.paired):
        raise InvalidConfigError(f"--floor {a.floor!r} needs --per-shape or --paired")
    if a.floor and a.metric != "frechet":
        raise InvalidConfigError(f"--floor holds Fréchet distances only, not --metric {a.metric!r}")
    shapes = lasa.resolve_shapes(a.shapes.strip())
    variants = [v.strip() for v in a.variants.split(",") if v.strip()]
    runs = load_summaries(a.summaries, a.replace)
    if a.per_shape or a.paired:
        table = protocol_table(runs, a.metric)
        priors = baselines = ()
        if a.floor:
            from esl_mjx.report.heldout_floor import INNER_PRIOR, START_PREDICTORS, as_table_rows
            from esl_mjx.run.run_dir import read_json

            table |= as_table_rows(read_json(a.floor))
            priors, baselines = START_PREDICTORS, (INNER_PRIOR,)
        table = {k: v for k, v in table.items() if k[1] in shapes}
        if a.paired:
            if not any(k[0] == a.paired for k in table):
                raise InvalidConfigError(f"--paired {a.paired!r}: no held-out runs of it in the files given")
            print(format_paired(paired_against(table, variants, a.paired, shapes), a.paired, a.metric))
            return
        print(format_shapes_table(table, variants, esl=a.esl,
                                  protocol=a.protocol, priors=priors, baselines=baselines))
        return
    if a.warm_start and a.per_run:
        print(format_warm_start_runs(runs, shapes))
        return
    print(format_warm_start_table(runs, shapes, a.training_demos) if a.warm_start
          else format_protocol_table(protocol_table(runs, a.metric), shapes, a.metric))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
