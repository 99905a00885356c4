"""The whole story in one command, offline on a small CPU: learn S, write it with a Panda.

    python -m train.story --workdir runs/story

1. trains an ESL on LASA ``Sshape`` (a small CPU default: 1000 reservoir nodes; the model's
   recipe, a ridge readout with corrective copies chosen on inner folds, ``--steps N`` BPTT steps
   after it (default the model's: none); ``--nodes 5000`` is the paper's size;
   ``train/configs/story.py``) in ``WORKDIR/train``;
2. deploys it on the simulated Panda (dm_control suite task ``panda_write``, mink IK,
   closed loop on the observed pen) without and with joint noise;
3. writes ``WORKDIR/story.json`` (training and deployment metrics, timings),
   ``WORKDIR/story.mp4`` (the noisy deployment, ink and ghosted demo) and ``story.png``
   (:func:`tasks.story.run_story`).

Menagerie's Panda is looked up first: without it (``MENAGERIE_ROOT`` unset or wrong, and no cached
copy) the command prints one line saying how to get it and exits 2, having written nothing.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import add_progress, parse_floats, parser, run_cli
from tasks.story import run_story
from train.configs.story import story_config

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("train.story", __doc__)
    p.add_argument("--workdir", default="runs/story")
    p.add_argument("--shape", default="Sshape")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nodes", type=int, default=1000, help="reservoir nodes (paper: 5000)")
    p.add_argument("--steps", type=int, default=None, help="BPTT steps after the ridge fit (default: the model's, 0)")
    p.add_argument("--noise", default="0.005", help="joint noise sigma (rad) of the deployment")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--every", type=int, default=4, help="control steps per video frame")
    add_progress(p)
    return p


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    (noise,) = parse_floats(args.noise, "--noise")
    if args.width % 2 or args.height % 2 or min(args.width, args.height) < 16 or args.every < 1:
        raise InvalidConfigError(f"--width/--height {args.width}x{args.height} must be even and >= 16, --every >= 1")
    s = run_story(story_config(args.shape, args.seed, args.nodes, args.steps), args.workdir, noise=noise,
                  width=args.width, height=args.height, every=args.every, progress=not args.no_progress)
    clean, noisy = s["sim"]["0"], s["sim"][f"{noise:g}"]
    print(f"{s['shape']}: model Fréchet {s['train']['frechet_mean']:.2f} (closed loop, no arm); on the Panda "
          f"{clean['frechet']:.2f} (no noise), {noisy['frechet']:.2f} (joint noise {noise:g} rad); "
          f"video {s['video']['path']}; {s['seconds']['total']:.0f} s in all")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
