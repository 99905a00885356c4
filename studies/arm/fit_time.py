"""Wall time and compilation of one held-out LASA run of an arm-study label, in a fresh process.

    python -m studies.arm fit-time [--label kinematic] [--kinematic esl_cv] [--shape S] [--seed 1] [--fold 0]
        [--push] [--seeds 1,2,3 [--common-width]]

:func:`studies.arm.config.study_config` (``--push``: with the LASA push evaluation the study leaves out)
through :func:`esl_mjx.learn.pipeline.train_and_evaluate` into a temporary folder; prints one JSON line:
seconds, the programs compiled and their seconds (:mod:`esl_mjx.run.compile_log`), the ridge selection's
seconds and its ridge fits' share (``warm_start.json``), the held-out Fréchet, the load average before and
after. ``--seeds``: those seeds fitted in turn in this one process instead of ``--seed``, one line each
(what a later seed compiles is what the programs of the earlier ones did not serve); ``--common-width``:
every seed's reservoir padded to the widest of theirs (``ReservoirConfig.ell_width``), as the arm study
pads its seeds. Run it with nothing else on the machine.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import tempfile
import time

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.run.cli import parser, run_cli


def _main(argv):
    p = parser("studies.arm fit-time", __doc__)
    p.add_argument("--label", default="kinematic")
    p.add_argument("--kinematic", default="esl_cv", help="the ESL variant of the kinematic label")
    p.add_argument("--shape", default="S")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--fold", type=int, default=0)
    p.add_argument("--push", action="store_true")
    p.add_argument("--seeds", default=None, help="comma-separated seeds fitted in turn in this process")
    p.add_argument("--common-width", action="store_true", help="with --seeds: reservoirs padded to the widest")
    a = p.parse_args(argv)
    from esl_mjx.data.lasa import resolve_name
    from esl_mjx.errors import InvalidConfigError
    from esl_mjx.learn.pipeline import train_and_evaluate
    from esl_mjx.run import compile_log
    from studies.arm.config import study_config, with_common_width

    try:
        seeds = [int(s) for s in a.seeds.split(",")] if a.seeds else [a.seed]
    except ValueError:
        raise InvalidConfigError(f"--seeds {a.seeds!r}: not comma-separated integers") from None
    if a.common_width and not a.seeds:
        raise InvalidConfigError("--common-width needs --seeds")
    cfgs = [study_config(a.label, resolve_name(a.shape), s, a.fold, kinematic=a.kinematic) for s in seeds]
    if a.common_width:
        cfgs = with_common_width(cfgs)
    compile_log.start()
    for seed, cfg in zip(seeds, cfgs):
        if a.push:
            cfg = dataclasses.replace(cfg, evaluation=dataclasses.replace(cfg.evaluation, push_radii=(2.0, 5.0, 10.0)))
        load, before = os.getloadavg(), compile_log.totals()
        t = time.perf_counter()
        with tempfile.TemporaryDirectory() as wd:
            m = train_and_evaluate(cfg, wd, progress=False)
            warm = json.loads((pathlib.Path(wd) / "warm_start.json").read_text()).get("seconds", {})
        built = {k: v - before[k] for k, v in compile_log.totals().items() if k in ("compiles", "compile_s", "trace_s")}
        print(json.dumps(dict(label=a.label, kinematic=a.kinematic, shape=cfg.shape, seed=seed, fold=a.fold,
                              push=a.push, ell_width=cfg.reservoir.ell_width,
                              wall_s=round(time.perf_counter() - t, 1),
                              compiles=built["compiles"], compile_s=round(built["compile_s"], 2),
                              trace_s=round(built["trace_s"], 2), selection_s=round(warm.get("selection", 0.0), 1),
                              ridge_fits_s=round(warm.get("ridge_fits", 0.0), 1), ridge_fits=warm.get("fits", 0),
                              heldout_frechet=m["frechet_mean"], loadavg_before=load[0],
                              loadavg_after=os.getloadavg()[0])), flush=True)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)
