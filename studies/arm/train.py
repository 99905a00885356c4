"""Train the LASA-side labels of the arm study: kinematic ESL, FF, FF + Ens, and the noise control.

    python -m studies.arm train --label {kinematic,ff,ff_ens} --shape S --seed N --fold K --workdir DIR [--steps N]
    python -m studies.arm train --label noise_control --kinematic KIN --workdir DIR
        [--noise SIGMA] [--end-to-end E2E] [--arms 12] [--points 1000] [--model-xml PATH]

The first form is a held-out LASA run (``studies/arm/config.py``: demo K never seen). The second
measures, on the arm, the feedback error the joint noise SIGMA causes the kinematic ESL ``KIN`` on its
training demos and writes it to ``DIR/noise_match.json`` (:mod:`studies.arm.noise_match`); with
``--end-to-end`` it then trains the control: KIN's recipe with that feedback noise and as many LASA
steps as KIN's plus E2E's sim steps (SIGMA defaults to E2E's training noise, and must equal it), and
adds the match to its ``metrics.json`` (:mod:`studies.arm.control`). The end-to-end run itself is
``train.sim --init-run KIN``. Reruns resume (the measurement is kept). User errors exit with status 2
and one line on stderr, before anything is written.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli, writable_dir
from studies.arm.records import LABELS

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m studies.arm train", description=__doc__.splitlines()[0])
    p.add_argument("--label", required=True, choices=[x for x in LABELS if not x.endswith("end_to_end")])
    p.add_argument("--workdir", required=True)
    p.add_argument("--shape", default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--fold", type=int, default=None)
    p.add_argument("--steps", type=int, default=None, help="LASA gradient steps (default: the config's)")
    p.add_argument("--kinematic", default=None, help="noise_control: the kinematic ESL run it is matched to")
    p.add_argument("--end-to-end", default=None, help="noise_control: the end-to-end run whose steps it matches")
    p.add_argument("--noise", default=None, help="noise_control: joint noise σ (rad) measured at")
    p.add_argument("--arms", type=int, default=12, help="noise_control: arms of the measurement")
    p.add_argument("--points", type=int, default=1000, help="noise_control: pen points per measured drawing")
    p.add_argument("--model-xml", default=None)
    p.add_argument("--compilation-cache", default=None, help="persistent XLA cache directory")
    p.add_argument("--no-progress", action="store_true")
    return p


def _lasa_label(args) -> None:
    from esl_mjx.data.lasa import resolve_name
    from esl_mjx.learn.pipeline import train_and_evaluate
    from studies.arm.config import study_config

    if None in (args.shape, args.seed, args.fold):
        raise InvalidConfigError(f"--label {args.label} needs --shape, --seed and --fold")
    cfg = study_config(args.label, resolve_name(args.shape), args.seed, args.fold, args.steps)
    writable_dir(args.workdir, "--workdir")
    m = train_and_evaluate(cfg, args.workdir, progress=not args.no_progress)
    print(f"{args.label} {m['shape']} seed {m['seed']} fold {cfg.fold}: LASA Fréchet {m['frechet_mean']:.3f} "
          f"({m['steps']} steps, {m['train_seconds']:.0f} s)")


def _noise_control(args) -> None:
    from esl_mjx.data import lasa
    from esl_mjx.learn.protocol import split
    from studies.arm.control import end_to_end_steps, kinematic_config, measured_match, train_control
    from studies.arm.scoring import check_points

    if args.kinematic is None or (args.noise is None and args.end_to_end is None):
        raise InvalidConfigError("--label noise_control needs --kinematic and --noise or --end-to-end")
    kin = kinematic_config(args.kinematic)
    sigma = None if args.noise is None else parse_floats(args.noise, "--noise")
    if sigma is not None and (len(sigma) != 1 or not sigma[0] > 0):
        raise InvalidConfigError(f"--noise {args.noise!r}: one joint noise σ > 0")
    sim_steps, e2e_noise = end_to_end_steps(args.end_to_end, kin) if args.end_to_end else (None, None)
    sigma = e2e_noise if sigma is None else sigma[0]
    if e2e_noise is not None and sigma != e2e_noise:
        raise InvalidConfigError(f"--noise {sigma:g}: the end-to-end run trained at {e2e_noise:g}")
    data = lasa.load(kin.shape)
    check_points(args.points, data.pos.shape[1], data.name)
    if args.arms < 1:
        raise InvalidConfigError(f"--arms {args.arms}: must be >= 1")
    wd = writable_dir(args.workdir, "--workdir")
    match = measured_match(wd, args.kinematic, kin, sigma, data.pos[list(split(kin.protocol, kin.fold)[0])],
                           args.arms, args.points, args.model_xml)
    print(f"noise_control seed {kin.seed}: feedback RMS error {match['rms_noisy']:.3f} at σ={sigma:g}, "
          f"{match['rms_clean']:.3f} at 0 (LASA units) -> input_noise {match['input_noise']:.4f}", flush=True)
    if sim_steps is None:
        return
    cfg = train_control(wd, kin, match, sim_steps, args.end_to_end, progress=not args.no_progress)
    print(f"noise_control seed {kin.seed}: {cfg.optimiser.steps} LASA steps ({kin.optimiser.steps} + {sim_steps} sim) "
          f"at input_noise {cfg.data.input_noise:.4f}")


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    if args.compilation_cache:
        import jax

        jax.config.update("jax_compilation_cache_dir", args.compilation_cache)
    (_noise_control if args.label == "noise_control" else _lasa_label)(args)


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
