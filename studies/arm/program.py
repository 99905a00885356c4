"""The whole arm study in one process: every label, every seed, the end-to-end fine-tune as one program.

    python -m studies.arm program --out DIR [--runs DIR] [--seeds 0,1,2,3,4] [--shape S] [--fold 0]
        [--kinematic esl_cv] [--sigma 0,0.005,0.01] [--repeats 8] [--points 1000] [--lasa-steps N] [--nodes N]
        [--e2e-steps 200] [--e2e-arms 32] [--e2e-points 97] [--e2e-noise 0.01] [--e2e-lr 1e-5]
        [--e2e-train embed] [--e2e-lr-scale readout=0.1] [--e2e-init kinematic|noise_control]
        [--e2e-ik-iterations 2] [--e2e-timestep 0.002] [--select-arms 32] [--select-every 5] [--ff-e2e]
        [--no-compile-ahead] [--until SECONDS]
        [--match-arms 12] [--match-points 1000] [--resamples 10000] [--model-xml PATH] [--compilation-cache DIR]

In order, each step's output in ``DIR`` as soon as it exists (a GPU call cut off keeps what it reached;
the comparison the study is for comes first): the held-out LASA run of the kinematic ESL for every
seed (``RUNS/kinematic_<seed>``, :func:`studies.arm.config.study_config`: the ESL variant ``--kinematic``);
the end-to-end fine-tune of every seed's kinematic ESL through MJX + IK + reservoir in one compiled program
(:mod:`studies.arm.e2e_seeds`, its curves in ``e2e_curves.json``; no step starts ``--until`` seconds
after the start); ``kinematic`` and ``end_to_end`` on the arm (``study.json``); the LASA runs of ``ff``
and ``ff_ens`` and those on the arm; ``noise_control`` (the feedback noise the joint noise causes,
measured on the arm, then the kinematic recipe trained with it for as many more steps as the fine-tune
took: :mod:`studies.arm.control`) and it on the arm; with ``--ff-e2e``, every seed's FF fine-tuned the
same way in a second program, for as many steps as the ESL's took (``--until`` does not cut it), and
evaluated (``ff_end_to_end``); the report ``results_sim.md``. With ``--e2e-init noise_control`` the
control is trained right after the kinematic fits (its steps matched to ``--e2e-steps``, the planned
fine-tune) and the ESL's fine-tune starts from it instead of the kinematic ESL, so ``end_to_end − noise_control``
is what training through the arm adds to the control. ``--e2e-ik-iterations`` and ``--e2e-timestep`` set the
writer the fine-tunes train and select through (``SimConfig.ik_iterations``, ``.timestep``: 1 and 0.005 cut the
control step's gradient to 0.30× on the H100, docs/benchmarks.md); every evaluation, and the control's noise
match, keep the reference writer. Each fine-tune's stacked step is compiled in a thread as soon as the first seed's
starting run exists (:func:`studies.arm.e2e_seeds.precompile`), beside the other seeds' fits, the controls
and the evaluations before it (``--no-compile-ahead``: where it starts). Every evaluation draws the held-out demo
``--repeats`` times per sigma with the seed's noise keys, the seeds of one architecture in one compiled
program (:mod:`studies.arm.scoring`). A rerun resumes every step. Bad input (a sigma list that is not
increasing, a segment longer than the drawing, a seed listed twice, arms that do not split over the
devices, a ``--kinematic`` that is no ESL variant) is one line on stderr and status 2 before anything is
written.
"""

from __future__ import annotations

import pathlib
import time

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import add_compilation_cache, parse_floats, parse_ints, parser, run_cli, use_compilation_cache

__all__ = ["main"]


def _parser():
    p = parser("studies.arm program", __doc__)
    p.add_argument("--out", required=True)
    p.add_argument("--runs", default=None, help="folder of the run folders (default OUT/runs)")
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--shape", default="S")
    p.add_argument("--fold", type=int, default=0)
    p.add_argument("--kinematic", default="esl_cv", help="the ESL variant of the kinematic label (and its control)")
    p.add_argument("--sigma", default="0,0.005,0.01")
    p.add_argument("--repeats", type=int, default=8)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--lasa-steps", type=int, default=None, help="LASA steps of every label (default: the configs')")
    p.add_argument("--nodes", type=int, default=None, help="reservoir nodes of every label (a dry run's; default 5000)")
    p.add_argument("--e2e-steps", type=int, default=200)
    p.add_argument("--e2e-arms", type=int, default=32, help="arms per seed and step")
    p.add_argument("--e2e-points", type=int, default=97, help="pen points of each training segment")
    p.add_argument("--e2e-noise", type=float, default=0.01, help="joint noise (rad) in training")
    p.add_argument("--e2e-lr", type=float, default=1e-5)
    p.add_argument("--e2e-train", default="embed", help="modules fine-tuned, comma-separated ('' = all)")
    p.add_argument("--e2e-lr-scale", default="", help="per-module rates, e.g. readout=0.1 (comma-separated)")
    p.add_argument("--e2e-ik-iterations", type=int, default=2, help="IK iterations of the writer the fine-tune trains through")
    p.add_argument("--e2e-timestep", type=float, default=0.002, help="physics timestep (s) of that writer (0.005: 2 substeps)")
    p.add_argument("--select-arms", type=int, default=32, help="arms of the fixed validation batch per seed")
    p.add_argument("--select-every", type=int, default=5)
    p.add_argument("--e2e-init", default="kinematic",
                   help="the policy the ESL's fine-tune starts from (noise_control: trained first, for --e2e-steps)")
    p.add_argument("--ff-e2e", action="store_true", help="also FF fine-tuned end to end through the same program")
    p.add_argument("--no-compile-ahead", dest="compile_ahead", action="store_false",
                   help="compile each fine-tune's step where it starts, not in a thread beside the fits before it")
    p.add_argument("--until", type=float, default=None, help="seconds after the start when no e2e step starts")
    p.add_argument("--match-arms", type=int, default=12)
    p.add_argument("--match-points", type=int, default=1000)
    p.add_argument("--resamples", type=int, default=10000)
    p.add_argument("--model-xml", default=None)
    add_compilation_cache(p)
    return p


def _checked(a):
    """The arguments' values, every one checked before anything is written."""
    from esl_mjx.data import lasa
    from esl_mjx.sim.data_parallel import check_batch, make_mesh
    from studies.arm.config import study_config
    from studies.arm.scoring import check_points, check_sigmas

    seeds = parse_ints(a.seeds, "--seeds", lo=0)
    if len(set(seeds)) != len(seeds):
        raise InvalidConfigError(f"--seeds {a.seeds!r}: a seed is listed twice")
    sigmas = check_sigmas(parse_floats(a.sigma, "--sigma"))
    if sigmas != sorted(sigmas):
        raise InvalidConfigError(f"--sigma {a.sigma!r}: the noise levels must be increasing")
    data = lasa.load(a.shape)
    length = data.pos.shape[1]
    check_points(a.points, length, data.name)
    check_points(a.e2e_points, length, data.name, "--e2e-points")
    check_points(a.match_points, length, data.name, "--match-points")
    if not 0 <= a.fold < data.pos.shape[0]:
        raise InvalidConfigError(f"--fold {a.fold}: must be 0..{data.pos.shape[0] - 1}")
    try:
        study_config("kinematic", data.name, seeds[0], a.fold, kinematic=a.kinematic)
    except InvalidConfigError as e:
        raise InvalidConfigError(f"--{e}") from None
    for flag in ("repeats", "e2e_steps", "select_every", "match_arms"):
        if getattr(a, flag) < 1:
            raise InvalidConfigError(f"--{flag.replace('_', '-')} {getattr(a, flag)}: must be >= 1")
    if a.e2e_init not in ("kinematic", "noise_control"):
        raise InvalidConfigError(f"--e2e-init {a.e2e_init!r}: must be kinematic or noise_control")
    mesh = make_mesh()
    check_batch(a.e2e_arms, mesh, "e2e arms")
    check_batch(a.select_arms, mesh, "select arms")
    if not (a.e2e_noise >= 0 and a.e2e_lr >= 0):
        raise InvalidConfigError(f"--e2e-noise {a.e2e_noise} and --e2e-lr {a.e2e_lr} must be >= 0")
    from esl_mjx.sim.config import SimConfig

    try:  # the modules and per-module rates of the fine-tune, as its configs will check them
        SimConfig(train_modules=tuple(m for m in a.e2e_train.split(",") if m),
                  lr_scale=tuple(m for m in a.e2e_lr_scale.split(",") if m))
    except InvalidConfigError as e:
        raise InvalidConfigError(f"--e2e-train {a.e2e_train!r} --e2e-lr-scale {a.e2e_lr_scale!r}: {e}") from None
    try:  # the training writer's settings, as the fine-tune's config will check them
        SimConfig(ik_iterations=a.e2e_ik_iterations, timestep=a.e2e_timestep)
    except InvalidConfigError as e:
        raise InvalidConfigError(f"--e2e-ik-iterations {a.e2e_ik_iterations} --e2e-timestep {a.e2e_timestep}: {e}") from None
    return seeds, sigmas, data


def _main(argv):
    a = _parser().parse_args(argv)
    t_start = time.time()
    seeds, sigmas, data = _checked(a)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    use_compilation_cache(a.compilation_cache)
    from studies.arm.study_run import run_study

    run_study(a, seeds, sigmas, data, out, t_start)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)
