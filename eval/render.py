"""Headless rollout videos with ink: a trained policy on one task, or a batch of MJX rollouts.

    python -m eval.render --run DIR --shape S --out s.mp4 [--noise 0.01] [--png s.png]
    python -m eval.render --qpos sim_rollouts.npz --out batch.mp4 [--shape S] [--tiles 4]

The first drives the ``panda_write`` task with the run's policy and renders the arm writing,
the ink following the pen and the demonstration ghosted faintly underneath. The second
replays saved joint positions ``qpos`` (levels, batch, T, 7), e.g. ``eval.sim_replay``'s
``sim_rollouts.npz``, as one tiled video: a row per level (noise scale), a column per
rollout (:mod:`tasks.rollout_video`). Frames are rendered every ``--every`` control steps
(10 ms each; 4 -> real time at 25 fps). Every user error (bad path, size, camera, shape,
missing checkpoint, damaged file) is reported before rendering starts.
"""

from __future__ import annotations

import argparse
import sys

from esl_mjx.run.cli import run_cli
from tasks.physics import CAMERAS
from tasks.rollout_video import render

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.render", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", help="training run directory: render the policy driving the task")
    src.add_argument("--qpos", help="npz with qpos (levels, batch, T, 7): render a tiled replay")
    p.add_argument("--shape", default=None,
                   help="LASA shape (task); required with --run; with --qpos ghosts its 7 demos (default: the file's demo)")
    p.add_argument("--out", default=None, help="output video (.mp4)")
    p.add_argument("--png", default=None, help="also write the final frame (.png)")
    p.add_argument("--noise", type=float, default=0.0, help="joint noise sigma (rad) with --run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demo", type=int, default=0, help="reference demonstration 0..6 with --run")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--camera", default="front", choices=[*CAMERAS, "board_cam"])
    p.add_argument("--every", type=int, default=4, help="control steps per frame")
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--tiles", type=int, default=4, help="rollouts per level shown with --qpos")
    return p


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    stats, result = render(**vars(args))
    if result is not None:
        print(f"frechet={result['frechet']:.3f} mean_reward={result['mean_reward']:.3f}", end=" ")
    wrote = " ".join(p for p in (args.out, args.png) if p)
    print(f"wrote {wrote}: {stats['frames']} frames, {stats['fps']:.1f} frames/s")


if __name__ == "__main__":
    sys.exit(run_cli(main))
