"""``python -m studies recovery ...`` == ``python -m studies.recovery {run,runs,rescore,report,table}`` (module docstring of :mod:`studies.recovery`)."""

from __future__ import annotations

import argparse
import pathlib

from esl_mjx.run.cli import parse_ints, run_cli, writable_dir
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m studies.recovery", description="recovery with generalisation")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="every registered recipe on held-out folds of one shape")
    r.add_argument("--shape", required=True)
    r.add_argument("--folds", default="0,1,2,3,4,5,6")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--nodes", type=int, default=None, help="reservoir size (default the config's; smaller: smoke tests)")
    r.add_argument("--recipes", default=None, help="comma-separated registered recipes (default: all) and only the settings they need")
    r.add_argument("--out", required=True)
    s = sub.add_parser("runs", help="score the held-out runs of a train.sweep workdir the same way")
    s.add_argument("--sweep", required=True)
    s.add_argument("--out", required=True)
    q = sub.add_parser("rescore", help="refit and score anew the picks of some recipes on some folds of a run record")
    q.add_argument("record")
    q.add_argument("--folds", default="0,3,6")
    q.add_argument("--recipes", default="recover,corr_joint")
    q.add_argument("--out", required=True)
    t = sub.add_parser("report", help="the table from JSON records")
    t.add_argument("files", nargs="+")
    w = sub.add_parser("table", help="pipeline sweeps against the templates and FF's records, and the rule for the default")
    w.add_argument("files", nargs="+", help="train.sweep summaries (the candidates' and the templates')")
    w.add_argument("--recorded", nargs="*", default=[], help="protocol records whose ff and ff_ens runs are read (no pushes)")
    w.add_argument("--replace", nargs="*", default=[], help="protocol records read last whose FF runs replace those (re-runs)")
    w.add_argument("--candidates", default="esl_dart_mix")
    w.add_argument("--models", default="esl_dart_mix,esl_cv,inner_prior,shifted_mean,ff,ff_ens")
    w.add_argument("--reference", default="inner_prior", help="the model the others are paired with")
    w.add_argument("--leave-out", default="", help="shapes also left out of a second set (e.g. the ones that gave the idea)")
    a = p.parse_args(argv)
    if a.cmd == "table":
        from esl_mjx.data import lasa
        from esl_mjx.report.protocols import load_summaries
        from studies.recovery.table import table_text

        names = lambda text: [x.strip() for x in text.split(",") if x.strip()]
        left = lasa.resolve_shapes(a.leave_out) if a.leave_out else []
        rest = [s for s in lasa.SHAPES if s not in left]
        runs = load_summaries(a.files)  # and FF's runs of the records (their ESL runs are other recipes')
        runs |= {k: r for k, r in load_summaries(a.recorded, a.replace, variants=("ff", "ff_ens")).items() if k not in runs}
        print(table_text(runs, names(a.candidates), names(a.models), a.reference,
                         subsets={f"the {len(rest)} shapes without {', '.join(left)}": rest} if left else None))
        return
    if a.cmd == "report":
        from studies.recovery.report import report

        print(report([read_json(f) for f in a.files]))
        return
    out = pathlib.Path(a.out)
    if a.cmd == "run":
        from esl_mjx.data import lasa
        from studies.recovery.run import run_shape

        lasa.load(a.shape)  # an unknown shape, or folds out of range, are refused before anything is written
        folds = parse_ints(a.folds, "--folds", lo=0, hi=6)
        from studies.recovery.recipes import RECIPES

        wanted = None if a.recipes is None else [r.strip() for r in a.recipes.split(",") if r.strip()]
        bad = [r for r in wanted or () if r not in RECIPES] + ([] if wanted is None or wanted else ["(none)"])
        if bad:
            from esl_mjx.errors import InvalidConfigError

            raise InvalidConfigError(f"--recipes: {bad[0]!r} is not a registered recipe: {', '.join(RECIPES)}")
        writable_dir(str(out.parent), "--out")
        run_shape(a.shape, folds, out, a.seed, a.nodes, recipes=wanted)
    elif a.cmd == "rescore":
        from studies.recovery.recipes import RECIPES
        from studies.recovery.run import rescore_picks

        record = read_json(a.record)
        recipes = [r.strip() for r in a.recipes.split(",") if r.strip()]
        folds = parse_ints(a.folds, "--folds", lo=0, hi=6)
        bad = [r for r in recipes if r not in RECIPES] + [f"fold {k}" for k in folds if str(k) not in record.get("folds", {})]
        if bad:
            from esl_mjx.errors import InvalidConfigError

            raise InvalidConfigError(f"rescore: {bad[0]!r} is not in {a.record} / the registered recipes")
        writable_dir(str(out.parent), "--out")
        rescore_picks(record, folds, recipes, out)
    else:
        from studies.recovery.run import score_runs

        summary = read_json(pathlib.Path(a.sweep) / "summary.json")  # a missing sweep is refused before writing
        writable_dir(str(out.parent), "--out")
        score_runs(pathlib.Path(a.sweep), out, summary)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
