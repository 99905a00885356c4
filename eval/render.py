"""Headless rollout videos with ink: a trained policy on one task, or a batch of MJX rollouts.

    python -m eval.render --run DIR --shape S --out s.mp4 [--noise 0.01] [--png s.png]
    python -m eval.render --qpos sim_rollouts.npz --out batch.mp4 [--shape S] [--tiles 4]

The first drives the ``panda_write`` task with the run's policy (``eval.policy``) and
renders the arm writing, the ink following the pen and the demonstration ghosted
faintly underneath. The second replays saved joint positions ``qpos`` (levels, batch,
T, 7), e.g. the sim engineer's ``sim_rollouts.npz``, as one tiled video: a row per
level (noise scale), a column per rollout. Frames are rendered every ``--every``
control steps (10 ms each; 4 -> real time at 25 fps). Every user error (bad path, size,
camera, shape, missing checkpoint) is reported before rendering starts.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np
from tqdm import tqdm

import tasks
from esl_mjx.data import lasa
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import run_cli
from tasks.board_affine import BoardAffine
from tasks.physics import CAMERAS
from tasks.rendering import InkRenderer, pen_tips, tile
from tasks.video_file import VideoFile, write_png

__all__ = ["frame_times", "render_video", "load_qpos", "main"]

_BOARD = BoardAffine.from_mapping(BoardMapping())  # the default mapping of the suite and the writer


def frame_times(steps: int, every: int) -> list[int]:
    """Indices of the qpos rows shown: 0, every, 2 every, ..., always ending on ``steps - 1``."""
    times = list(range(0, steps, every))
    return times if times[-1] == steps - 1 else times + [steps - 1]


def render_video(qpos, out: str | None, *, ghost=None, png: str | None = None, width: int = 320,
                 height: int = 240, camera: str = "front", every: int = 4, fps: float = 25.0,
                 cols: int | None = None, progress: bool = True) -> dict[str, float]:  # fmt: skip
    """Renders rollouts ``qpos`` (n, T, 7) as tiles (``cols`` per row) into ``out`` and/or ``png``.

    Args:
      qpos: joint positions of ``n`` rollouts of equal length T.
      ghost: optional demonstrations (k, m, 3) in world metres, drawn faint in every tile.
      png: also write the final frame here.
    Returns: ``{"frames", "seconds", "fps"}`` of the rendering.
    """
    q = np.asarray(qpos, dtype=np.float64)
    n, steps = q.shape[:2]
    cols = cols or n
    times = frame_times(steps, every) if out else [steps - 1]  # a picture alone needs one frame
    shape = (height * -(-n // cols), width * cols)
    t0 = time.perf_counter()
    with InkRenderer(width, height, camera) as r:
        tips = [pen_tips(r.model, qi) for qi in q]  # (T, 3) each
        with VideoFile(out, shape, fps) if out else _NoVideo() as video:
            for t in tqdm(times, desc="render", unit="frame", disable=not progress, file=sys.stderr):
                frame = tile([r.render(q[i, : t + 1], ghost, tips[i][: t + 1]) for i in range(n)], cols)
                video.add(frame)
    seconds = time.perf_counter() - t0
    if png:
        write_png(png, frame)
    return {"frames": len(times), "seconds": seconds, "fps": len(times) / seconds}


class _NoVideo:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def add(self, frame) -> None:
        pass


def load_qpos(path: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``qpos`` of an ``.npz`` as (levels, batch, T, 7) (fewer leading axes are added), and
    its ``demo`` (T, 2) in LASA units when the file has one (``eval.sim_replay`` writes it)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise InvalidConfigError(f"--qpos file {path!r} does not exist")
    with np.load(p) as z:
        if "qpos" not in z:
            raise InvalidConfigError(f"--qpos file {path!r} has no 'qpos' array (keys: {', '.join(z.files)})")
        q = np.asarray(z["qpos"], dtype=np.float64)
        demo = np.asarray(z["demo"], dtype=np.float64) if "demo" in z else None
    while q.ndim < 4:
        q = q[None]
    if q.ndim != 4 or q.shape[-1] != 7 or q.shape[2] < 2 or not np.all(np.isfinite(q)):
        raise InvalidConfigError(f"--qpos must be finite (levels, batch, T, 7) with T >= 2, got {q.shape}")
    if demo is not None and (demo.ndim != 2 or demo.shape[-1] != 2):
        raise InvalidConfigError(f"--qpos file's 'demo' must be (T, 2), got {demo.shape}")
    return q, demo


def _ghost(shape: str | None, demo: int | None) -> np.ndarray | None:
    """Demonstrations of ``shape`` on the board (k, 1000, 3): one demo, or all seven."""
    if shape is None:
        return None
    pos = np.asarray(lasa.load(shape).pos)  # (7, 1000, 2)
    return _BOARD.to_board(pos if demo is None else pos[demo : demo + 1])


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


def _check(args) -> None:
    if not args.out and not args.png:
        raise InvalidConfigError("give --out FILE.mp4 and/or --png FILE.png")
    if args.out and not args.out.lower().endswith(".mp4"):
        raise InvalidConfigError(f"--out {args.out!r} must end in .mp4")
    if args.png and not args.png.lower().endswith(".png"):
        raise InvalidConfigError(f"--png {args.png!r} must end in .png")
    if args.width < 16 or args.height < 16 or args.width % 2 or args.height % 2:
        raise InvalidConfigError(f"--width/--height {args.width}x{args.height} must be even and >= 16")
    for flag, v in (("--every", args.every), ("--tiles", args.tiles)):
        if v < 1:
            raise InvalidConfigError(f"{flag} {v} must be >= 1")
    if not (np.isfinite(args.noise) and args.noise >= 0):
        raise InvalidConfigError(f"--noise {args.noise} must be finite and >= 0")
    if args.run and args.shape is None:
        raise InvalidConfigError("--run needs --shape NAME")


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    _check(args)
    shape = tasks.resolve_task("panda_write", args.shape) if args.shape else None
    common = dict(png=args.png, width=args.width, height=args.height, camera=args.camera,
                  every=args.every, fps=args.fps)  # fmt: skip
    if args.run:
        from eval.policy import evaluate, load_run

        loaded = load_run(args.run)  # typed error before any compute
        episode, result = evaluate(loaded, shape, args.noise, args.seed, args.demo)
        stats = render_video(episode.qpos[None], args.out, ghost=_ghost(shape, args.demo), **common)
        print(f"frechet={result['frechet']:.3f} mean_reward={result['mean_reward']:.3f}", end=" ")
    else:
        q, demo = load_qpos(args.qpos)
        q = q[:, : args.tiles]  # (levels, tiles, T, 7)
        ghost = _ghost(shape, None) if shape else None if demo is None else _BOARD.to_board(demo)[None]
        stats = render_video(q.reshape(-1, *q.shape[2:]), args.out, ghost=ghost, cols=q.shape[1], **common)
    wrote = " ".join(p for p in (args.out, args.png) if p)
    print(f"wrote {wrote}: {stats['frames']} frames, {stats['fps']:.1f} frames/s")


if __name__ == "__main__":
    sys.exit(run_cli(main))
