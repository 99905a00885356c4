"""Train a policy for the simulated Panda: kinematic (LASA data only) or end to end through MJX.

    python -m train.sim --shape S --mode {kinematic,end_to_end} --batch N --noise SIGMA --seed N
        --workdir DIR [--steps N] [--init-run DIR] [--model esl] [--model-xml PATH] [--gpu] [--eval-noise σ,σ]

The run is :func:`esl_mjx.sim.pipeline.train_and_evaluate` of ``train/configs/sim.py``'s
``default_config()`` (``--gpu``: ``gpu_config()``) with the flags applied; ``DIR`` is a sim run
directory (:mod:`esl_mjx.sim.run_dir`) that ``eval.sim`` and ``load_policy`` read. Rerunning
resumes. ``--seed 0,1,2`` with ``{seed}`` in ``--workdir``/``--init-run`` trains several seeds in
one process (one compile). User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import (add_compilation_cache, add_progress, parse_floats, parser, run_cli, use_compilation_cache,
                             writable_dir)
from esl_mjx.sim.config import MODES

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("train.sim", __doc__)
    p.add_argument("--shape", required=True)
    p.add_argument("--mode", required=True, choices=MODES)
    p.add_argument("--model", default="esl")
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--noise", type=float, default=None)
    p.add_argument("--seed", default="0")
    p.add_argument("--workdir", required=True)
    p.add_argument("--steps", type=int, default=None, help="end-to-end steps (kinematic: LASA steps)")
    p.add_argument("--points", type=int, default=None, help="pen points per drawing (1000: whole demo)")
    p.add_argument("--segments", action="store_true",
                   help="end-to-end: random --points-long segments of the demos (reservoir burned in on the demo)")
    p.add_argument("--init-run", default=None)
    p.add_argument("--lr-peak", type=float, default=None, help="end-to-end peak learning rate")
    p.add_argument("--train", default=None, metavar="MODULES", help="end-to-end: comma-separated top-level "
                   "modules to fine-tune (embed = f_θ, readout = g_θ); default all")
    p.add_argument("--lr-scale", default=None, metavar="MODULE=FACTOR,...", help="end-to-end: per-module rates, "
                   "e.g. readout=0.1 trains g_θ at a tenth of the schedule")
    p.add_argument("--select-batch", type=int, default=None, metavar="N",
                   help="end-to-end: choose the kept parameters on one fixed batch of N arms (every 5 steps)")
    p.add_argument("--time-budget", type=float, default=None,
                   help="end-to-end: stop (checkpointed, resumable) after this many seconds of steps")
    p.add_argument("--deadline", type=float, default=None,
                   help="end-to-end: stop (checkpointed, resumable) once the clock passes this Unix time")
    p.add_argument("--eval-noise", default=None, metavar="SIGMAS",
                   help="comma-separated joint-noise σ (rad) of the evaluation on the arm (default: the config's)")
    p.add_argument("--ik-iterations", type=int, default=None,
                   help="the writer's IK steps per control step in training (default 2; 1 is faster)")
    p.add_argument("--timestep", type=float, default=None,
                   help="the writer's physics step in training, s (default 0.002; 0.005: 2 substeps)")
    p.add_argument("--model-xml", default=None)
    p.add_argument("--gpu", action="store_true", help="start from gpu_config() instead of the CPU default")
    p.add_argument("--no-remat", action="store_true")
    p.add_argument("--no-arm-eval", action="store_true", help="skip the scores on the arm (eval.sim does them)")
    add_compilation_cache(p)
    add_progress(p)
    return p


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise InvalidConfigError(f"--seed must be an integer or a comma-separated list, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise InvalidConfigError(f"--seed needs non-negative integers, got {text!r}")
    return seeds


def _overrides(args) -> dict:
    """The SimConfig fields (and ``lasa_steps``) the flags set."""
    over = {k: v for k, v in dict(batch=args.batch, noise=args.noise, points=args.points, lr_peak=args.lr_peak,
                                  time_budget=args.time_budget, deadline=args.deadline,
                                  select_batch=args.select_batch, ik_iterations=args.ik_iterations,
                                  timestep=args.timestep).items() if v is not None}
    if args.train is not None:
        over["train_modules"] = tuple(m.strip() for m in args.train.split(",") if m.strip())
    if args.lr_scale is not None:
        over["lr_scale"] = tuple(m.strip() for m in args.lr_scale.split(",") if m.strip())
    if args.steps is not None:
        over["steps" if args.mode == "end_to_end" else "lasa_steps"] = args.steps
    if args.eval_noise is not None:
        if args.no_arm_eval:
            raise InvalidConfigError(f"--eval-noise {args.eval_noise!r} and --no-arm-eval exclude each other")
        over["eval_noise"] = tuple(parse_floats(args.eval_noise, "--eval-noise"))
    if args.no_arm_eval:
        over["eval_noise"] = ()
    return dict(over, mode=args.mode, model_xml=args.model_xml, remat=not args.no_remat, segments=args.segments)


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    from esl_mjx.data.lasa import resolve_name
    from train.configs.sim import default_config, gpu_config

    use_compilation_cache(args.compilation_cache)
    seeds = _seeds(args.seed)
    if len(seeds) > 1 and ("{seed}" not in args.workdir or (args.init_run and "{seed}" not in args.init_run)):
        raise InvalidConfigError("several --seed values need '{seed}' in --workdir (and --init-run)")
    make = gpu_config if args.gpu else default_config
    configs = [make(args.model, resolve_name(args.shape), seed, **_overrides(args),
                    init_run=args.init_run.format(seed=seed) if args.init_run else None) for seed in seeds]
    from esl_mjx.sim.pipeline import preflight, train_and_evaluate

    preflight(configs)
    for seed in seeds:  # every output folder, before the writer compiles
        writable_dir(args.workdir.format(seed=seed), "--workdir")
    from esl_mjx.sim.evaluation import format_level
    from esl_mjx.sim.programs import SimPrograms
    from esl_mjx.sim.writer import build_writer

    # One per process (the seeds share its compiles), with the run's writer knobs (one set for every seed).
    programs = SimPrograms(build_writer(args.model_xml, **configs[0].writer_overrides))
    for seed, cfg in zip(seeds, configs):
        m = train_and_evaluate(cfg, args.workdir.format(seed=seed), programs=programs, progress=not args.no_progress)
        fr = "  ".join(f"σ={k}: {format_level(v)}" for k, v in m["eval"].items())
        print(f"{m['model']} {m['mode']} {m['shape']} seed {seed}: arm Fréchet {fr} "
              f"({m['steps']} steps, {m['train_seconds']:.0f} s, {m['diverged_arms']} diverged arms)")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
