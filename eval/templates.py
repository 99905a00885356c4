"""Score the no-model templates (start predictors drawn closed loop) as sweep runs, into one summary file.

    python -m eval.templates --shapes all --folds 0,1,2,3,4,5,6 --out docs/data/protocols/templates_cpu.json
    python -m eval.protocols --per-shape --shapes all --variants esl_cv,ff,shifted_mean,inner_prior SUMMARY.json... templates.json

Every run is :func:`esl_mjx.learn.templates.template_run`: the template made from the fold's training
demos and scored by the pipelines' own evaluation (held-out Fréchet, noise sweep, start perturbation,
convergence, pushes), under the name ``<template>/<shape>/fold<k>_seed<seed>`` that ``eval.protocols``
reads beside ``train.sweep``'s runs. The file is rewritten after every run; a rerun skips the runs it
holds (an interrupted call resumes). Templates: ``shifted_mean``, ``inner_prior`` (default),
``start_pair``, ``shifted_nearest``.
"""

from __future__ import annotations

import pathlib
import sys

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_ints, parser, run_cli

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.templates", __doc__)
    p.add_argument("--out", required=True, help="the summary JSON (read first if it exists: its runs are kept)")
    p.add_argument("--templates", default="shifted_mean,inner_prior")
    p.add_argument("--shapes", default="S,C,L", help="names, or 'all' / 'paper'")
    p.add_argument("--folds", default="0,1,2,3,4,5,6", help="held-out folds")
    p.add_argument("--seed", type=int, default=0, help="the noise sweep's keys")
    a = p.parse_args(argv)
    from esl_mjx.learn.templates import TEMPLATES

    names = [t.strip() for t in a.templates.split(",") if t.strip()]
    for t in names:
        if t not in TEMPLATES:
            raise InvalidConfigError(f"--templates: unknown template {t!r}; valid: {', '.join(TEMPLATES)}")
    shapes = lasa.resolve_shapes(a.shapes.strip())
    folds = parse_ints(a.folds, "--folds", lo=0, hi=6)
    out = pathlib.Path(a.out)
    if out.exists() and not out.is_file():
        raise InvalidConfigError(f"--out {a.out!r} is not a file")
    from esl_mjx.learn.sweep import summarise
    from esl_mjx.learn.templates import template_run
    from esl_mjx.run.run_dir import read_json, write_json

    runs = read_json(out) if out.is_file() else {}
    for shape in shapes:
        for k in folds:
            for t in names:
                key = f"{t}/{lasa.load(shape).name}/fold{k}_seed{a.seed}"
                if key in runs:
                    continue
                m = template_run(t, shape, "heldout", k, seed=a.seed)
                runs[key] = summarise(m) | {"predictor": m["predictor"]}
                write_json(out, runs)
                print(f"{key}: Fréchet {m['frechet_mean']:.3f} ({m['predictor']})", flush=True)
    print(f"{len(runs)} runs in {out}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
