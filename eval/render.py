"""Headless rollout videos with ink: a trained policy on one task, a batch of MJX rollouts, or a grid of policies.

    python -m eval.render --run DIR --shape S --out s.mp4 [--noise 0.01] [--png s.png] [--view top]
    python -m eval.render --qpos sim_rollouts.npz --out batch.mp4 [--shape S] [--tiles 4]
    python -m eval.render --grid RUN_S RUN_L ... --out grid.mp4 --png grid.png [--shapes S,L,...]

The first drives the ``panda_write`` task with the run's policy and renders the arm writing,
the ink following the pen and the demonstration ghosted faintly underneath. The second
replays saved joint positions ``qpos`` (levels, batch, T, 7), e.g. ``eval.sim_replay``'s
``sim_rollouts.npz``, as one tiled video: a row per level (noise scale), a column per
rollout (:mod:`tasks.rollout_video`). The third runs one trained policy per shape in the
closed loop on batched MJX and tiles the arms (:mod:`tasks.grid_video`). ``--view``: ``top``
(default; from above, the letter as written), ``shoulder`` (over the robot's right shoulder,
also reads), ``side`` (the pen's height). Frames are 640x480 (each tile) unless asked, rendered
every ``--every`` control steps (10 ms each; 4 -> real time at 25 fps). Every user error (bad
path, size, view, shape, missing checkpoint, damaged file) is one line and exit status 2,
before anything is written.
"""

from __future__ import annotations

import argparse
import sys

from esl_mjx.run.cli import parser, run_cli
from tasks.physics import DEFAULT_SIZE, DEFAULT_VIEW, VIEWS
from tasks.rollout_video import render

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("eval.render", __doc__)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", help="training run directory: render the policy driving the task")
    src.add_argument("--qpos", help="npz with qpos (levels, batch, T, 7): render a tiled replay")
    src.add_argument("--grid", nargs="+", metavar="RUN", help="run directories, one policy per shape: a tiled MJX video")
    p.add_argument("--shape", default=None,
                   help="LASA shape (task); required with --run; with --qpos ghosts its 7 demos (default: the file's demo)")
    p.add_argument("--out", default=None, help="output video (.mp4)")
    p.add_argument("--png", default=None, help="also write a still of the finished drawing, the arm parked clear (.png)")
    p.add_argument("--noise", type=float, default=0.0, help="joint noise sigma (rad) with --run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demo", type=int, default=0, help="reference demonstration 0..6 with --run")
    p.add_argument("--shapes", default=None, help="with --grid: comma-separated shapes, one per run (default: the runs')")
    p.add_argument("--width", type=int, default=DEFAULT_SIZE[0], help="pixels (of each tile)")
    p.add_argument("--height", type=int, default=DEFAULT_SIZE[1])
    p.add_argument("--view", default=DEFAULT_VIEW, help=f"camera: {', '.join(VIEWS)}")  # checked by render()
    p.add_argument("--every", type=int, default=4, help="control steps per frame")
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--tiles", type=int, default=4, help="rollouts per level shown with --qpos")
    p.add_argument("--cols", type=int, default=None, help="tiles per row (default: --qpos a level per row, --grid about square)")
    p.add_argument("--points", type=int, default=1000, help="pen points per drawing with --grid")
    return p


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    stats, result = render(**vars(args))
    if result is not None and "tiles" in result:
        print(" ".join(f"{t['shape']}:frechet={t['frechet']:.3f}" for t in result["tiles"]), end=" ")
    elif result is not None:
        print(f"frechet={result['frechet']:.3f} mean_reward={result['mean_reward']:.3f}", end=" ")
    wrote = " ".join(p for p in (args.out, args.png) if p)
    print(f"wrote {wrote}: {stats['frames']} frames, {stats['fps']:.1f} frames/s")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
