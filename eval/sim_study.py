"""The sim study of issue 19: trained runs -> ``study.json`` on the held-out demo, and its report.

    python -m eval.sim_study --runs DIR... --out STUDY.json [--sigma 0,0.0025,0.005,0.01,0.02]
        [--repeats 8] [--points 1000] [--model-xml PATH] [--compilation-cache DIR]
    python -m eval.sim_study --merge STUDY.json... --out STUDY.json
    python -m eval.sim_study --report STUDY.json --out docs/results_sim.md [--resamples 10000] [--seed 0]

``--runs``: every run directory (held out on one demo; labels kinematic, end_to_end, noise_control,
ff, ff_ens from the runs: :func:`esl_mjx.sim.study.records.study_label`) draws the held-out demo
``--repeats`` times per sigma with the same noise keys (:mod:`esl_mjx.sim.study.evaluate`); one record
per (label, seed, sigma). ``--merge``: studies of the same setup, evaluated apart, in one file.
``--report``: the Markdown report (:mod:`esl_mjx.report.sim_study`) printed and written into ``--out``
(its own section; the rest of the file stays). User errors (a bad sigma list, a drawing longer than
the demos, a run of another fold, a malformed study) exit with status 2 and one line on stderr,
writing nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli, writable_dir

__all__ = ["main", "STUDY_SIGMAS"]

STUDY_SIGMAS = "0,0.0025,0.005,0.01,0.02"  # issue 19's noise levels (rad)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.sim_study", description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", default=None)
    p.add_argument("--merge", nargs="+", default=None, metavar="STUDY_JSON")
    p.add_argument("--report", default=None, metavar="STUDY_JSON")
    p.add_argument("--out", required=True)
    p.add_argument("--sigma", default=STUDY_SIGMAS)
    p.add_argument("--repeats", type=int, default=8)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--resamples", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0, help="the report's bootstrap seed")
    p.add_argument("--model-xml", default=None)
    p.add_argument("--compilation-cache", default=None, help="persistent XLA cache directory")
    return p


def _out(path: str) -> pathlib.Path:
    out = pathlib.Path(path)
    writable_dir(str(out.parent), "--out's folder")
    if out.is_dir():
        raise InvalidConfigError(f"--out {path!r} is a folder")
    return out


def _evaluate(args) -> None:
    from esl_mjx.data import lasa
    from esl_mjx.sim.study.evaluate import check_points, check_runs, check_sigmas, evaluate_study
    from esl_mjx.sim.study.study_file import write_study

    sigmas = check_sigmas(parse_floats(args.sigma, "--sigma"))
    if args.repeats < 1:
        raise InvalidConfigError(f"--repeats {args.repeats}: must be >= 1")
    shape, fold, items = check_runs(args.runs)
    check_points(args.points, lasa.load(shape).pos.shape[1], shape)
    out = _out(args.out)
    if args.compilation_cache:
        import jax

        jax.config.update("jax_compilation_cache_dir", args.compilation_cache)
    from esl_mjx.sim.programs import SimPrograms
    from esl_mjx.sim.writer import build_writer

    study = evaluate_study(args.runs, sigmas, args.repeats, args.points, SimPrograms(build_writer(args.model_xml)))
    write_study(out, study)
    runs = ", ".join(f"{label} seed {cfg.seed}" for _, label, cfg in items)
    print(f"{len(study['records'])} records ({runs}) -> {out}")


def _merge(args) -> None:
    from esl_mjx.sim.study.study_file import merge_studies, read_study, write_study

    studies = [read_study(p) for p in args.merge]
    out = _out(args.out)
    merged = merge_studies(studies)
    write_study(out, merged)
    print(f"{len(merged['records'])} records from {len(studies)} studies -> {out}")


def _report(args) -> None:
    from esl_mjx.report.sim_study import format_report, write_report
    from esl_mjx.sim.study.study_file import read_study

    if args.resamples < 100:
        raise InvalidConfigError(f"--resamples {args.resamples}: must be >= 100")
    study = read_study(args.report)
    out = _out(args.out)
    text = format_report(study, args.resamples, args.seed)
    write_report(out, text)
    print(text, end="")


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    modes = [m for m in ("runs", "merge", "report") if getattr(args, m) is not None]
    if len(modes) != 1:
        raise InvalidConfigError("give exactly one of --runs, --merge and --report")
    dict(runs=_evaluate, merge=_merge, report=_report)[modes[0]](args)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
