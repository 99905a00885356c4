"""The arm study's trained runs -> ``study.json`` on the held-out demo, and its report.

    python -m studies.arm evaluate --runs DIR... --out STUDY.json [--sigma 0,0.0025,0.005,0.01,0.02]
        [--repeats 8] [--points 1000] [--model-xml PATH] [--compilation-cache DIR]
    python -m studies.arm merge STUDY.json... --out STUDY.json
    python -m studies.arm report STUDY.json --out docs/results/sim.md [--resamples 10000] [--seed 0]

``evaluate``: every run directory (held out on one demo; labels kinematic, end_to_end, noise_control,
ff, ff_ens from the runs: :func:`studies.arm.records.study_label`) draws the held-out demo
``--repeats`` times per sigma with the same noise keys (:mod:`studies.arm.scoring`); one record
per (label, seed, sigma). ``merge``: studies of the same setup, evaluated apart, in one file.
``report``: the Markdown report (:mod:`studies.arm.report`) printed and written into ``--out``
(its own section; the rest of the file stays). User errors (a bad sigma list, a drawing longer than
the demos, a run of another fold, a malformed study) exit with status 2 and one line on stderr,
writing nothing.
"""

from __future__ import annotations

import argparse
import pathlib

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli, writable_dir

__all__ = ["evaluate_main", "merge_main", "report_main", "STUDY_SIGMAS"]

STUDY_SIGMAS = "0,0.0025,0.005,0.01,0.02"  # the study's joint noise levels (rad)


def _parser(command: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=f"python -m studies.arm {command}", description=__doc__.splitlines()[0])


def _out(path: str) -> pathlib.Path:
    out = pathlib.Path(path)
    writable_dir(str(out.parent), "--out's folder")
    if out.is_dir():
        raise InvalidConfigError(f"--out {path!r} is a folder")
    return out


def _evaluate(argv: list[str] | None) -> None:
    p = _parser("evaluate")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--sigma", default=STUDY_SIGMAS)
    p.add_argument("--repeats", type=int, default=8)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--model-xml", default=None)
    p.add_argument("--compilation-cache", default=None, help="persistent XLA cache directory")
    args = p.parse_args(argv)
    from esl_mjx.data import lasa
    from studies.arm.scoring import check_points, check_runs, check_sigmas, evaluate_study
    from studies.arm.study_file import write_study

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


def _merge(argv: list[str] | None) -> None:
    p = _parser("merge")
    p.add_argument("studies", nargs="+", metavar="STUDY_JSON")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    from studies.arm.study_file import merge_studies, read_study, write_study

    studies = [read_study(f) for f in args.studies]
    out = _out(args.out)
    merged = merge_studies(studies)
    write_study(out, merged)
    print(f"{len(merged['records'])} records from {len(studies)} studies -> {out}")


def _report(argv: list[str] | None) -> None:
    p = _parser("report")
    p.add_argument("study", metavar="STUDY_JSON")
    p.add_argument("--out", required=True)
    p.add_argument("--resamples", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0, help="the report's bootstrap seed")
    args = p.parse_args(argv)
    from studies.arm.report import format_report, read_curves, write_report
    from studies.arm.study_file import read_study

    if args.resamples < 100:
        raise InvalidConfigError(f"--resamples {args.resamples}: must be >= 100")
    study = read_study(args.study)
    out = _out(args.out)
    text = format_report(study, args.resamples, args.seed, read_curves(args.study))
    write_report(out, text)
    print(text, end="")


def evaluate_main(argv: list[str] | None = None) -> int:
    return run_cli(_evaluate, argv)


def merge_main(argv: list[str] | None = None) -> int:
    return run_cli(_merge, argv)


def report_main(argv: list[str] | None = None) -> int:
    return run_cli(_report, argv)
