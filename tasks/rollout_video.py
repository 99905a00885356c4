"""Headless rollout videos with ink: a trained policy on one task, or a batch of saved MJX rollouts.

Any rollout reduces to joint positions ``qpos`` (n, T, 7) (:mod:`tasks.rendering` replays them);
:func:`render_video` renders ``n`` of them as tiles, a frame every ``every`` control steps
(10 ms each; 4 -> real time at 25 fps), into an mp4 and/or a still of the finished drawing into a
png (the arm parked clear of the board, :data:`tasks.rendering.PARKED_QPOS`). The
demonstration can be ghosted faintly underneath (:func:`demo_ghost`). :func:`render` is the whole
command ``python -m eval.render``: ``run`` drives the ``panda_write`` task with the run's policy
(:mod:`tasks.policy_runner`); ``qpos`` replays an ``.npz`` of (levels, batch, T, 7) as one tiled
video, a row per level (noise scale), a column per rollout; ``grid`` runs one policy per shape on
batched MJX (:mod:`tasks.grid_video`), a tile per shape with its own demo ghosted. Frames are
``DEFAULT_SIZE`` from ``DEFAULT_VIEW`` unless asked (:mod:`tasks.physics`: the views that read).
Every user error (bad path, size, view, shape, missing checkpoint, damaged file) is raised before
rendering starts.

>>> frame_times(10, 4), frame_times(9, 4)
([0, 4, 8, 9], [0, 4, 8])
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.board import BoardMapping
from tasks.board_affine import BoardAffine
from tasks.physics import DEFAULT_SIZE, DEFAULT_VIEW, VIEWS

__all__ = ["BOARD", "frame_times", "render_video", "load_qpos", "demo_ghost", "grid_cols", "render"]

BOARD = BoardAffine.from_mapping(BoardMapping())  # the default mapping of the suite and the writer


def frame_times(steps: int, every: int) -> list[int]:
    """Indices of the qpos rows shown: 0, every, 2 every, ..., always ending on ``steps - 1``."""
    times = list(range(0, steps, every))
    return times if times[-1] == steps - 1 else times + [steps - 1]


def render_video(qpos, out: str | None, *, ghost=None, png: str | None = None, width: int = DEFAULT_SIZE[0],
                 height: int = DEFAULT_SIZE[1], camera: str = DEFAULT_VIEW, every: int = 4, fps: float = 25.0,
                 cols: int | None = None, progress: bool = True) -> dict[str, float]:  # fmt: skip
    """Renders rollouts ``qpos`` (n, T, 7) as tiles (``cols`` per row) into ``out`` and/or ``png``.

    Args:
      qpos: joint positions of ``n`` rollouts of equal length T.
      ghost: optional demonstrations (k, m, 3) in world metres, drawn faint in every tile, or a
        list of ``n`` such arrays (or ``None``), one per tile.
      camera: a camera of :class:`~tasks.rendering.InkRenderer` (a view of ``VIEWS``).
      png: also write a still here: the whole drawing's ink with the arm parked clear of the
        board (:data:`~tasks.rendering.PARKED_QPOS`; the video's last frame shows the arm where
        it stopped, over the letter's end).
    Returns: ``{"frames", "seconds", "fps"}`` of the rendering.
    """
    from tqdm import tqdm

    from tasks.rendering import PARKED_QPOS, InkRenderer, pen_tips, tile
    from tasks.video_file import VideoFile, write_png

    q = np.asarray(qpos, dtype=np.float64)
    n, steps = q.shape[:2]
    cols = cols or n
    times = frame_times(steps, every) if out else []  # a picture alone needs only the still
    shape = (height * -(-n // cols), width * cols)
    t0 = time.perf_counter()
    ghosts = ghost if isinstance(ghost, list) else [ghost] * n
    with InkRenderer(width, height, camera) as r:
        tips = [pen_tips(r.model, qi) for qi in q]  # (T, 3) each
        with VideoFile(out, shape, fps) if out else _NoVideo() as video:
            for t in tqdm(times, desc="render", unit="frame", disable=not progress, file=sys.stderr):
                frame = tile([r.render(q[i, : t + 1], ghosts[i], tips[i][: t + 1]) for i in range(n)], cols)
                video.add(frame)
        still = tile([r.render(q[i], ghosts[i], tips[i], pose=PARKED_QPOS) for i in range(n)], cols) if png else None
    seconds = time.perf_counter() - t0
    if png:
        write_png(png, still)
    frames = len(times) if out else 1
    return {"frames": frames, "seconds": seconds, "fps": frames / seconds}


class _NoVideo:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def add(self, frame) -> None:
        pass


def load_qpos(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """``qpos`` of an ``.npz`` as (levels, batch, T, 7) (fewer leading axes are added), and
    its ``demo`` (T, 2) in LASA units when the file has one (``eval.sim_replay`` writes it)."""
    from esl_mjx.run.run_dir import read_npz

    if not os.path.isfile(path):
        raise InvalidConfigError(f"--qpos file {str(path)!r} does not exist")
    z = read_npz(path)  # a cut or damaged file: RunFileError naming it
    if "qpos" not in z:
        raise InvalidConfigError(f"--qpos file {str(path)!r} has no 'qpos' array (keys: {', '.join(z)})")
    q = np.asarray(z["qpos"], dtype=np.float64)
    demo = np.asarray(z["demo"], dtype=np.float64) if "demo" in z else None
    while q.ndim < 4:
        q = q[None]
    if q.ndim != 4 or q.shape[-1] != 7 or q.shape[2] < 2 or not np.all(np.isfinite(q)):
        raise InvalidConfigError(f"--qpos must be finite (levels, batch, T, 7) with T >= 2, got {q.shape}")
    if demo is not None and (demo.ndim != 2 or demo.shape[-1] != 2):
        raise InvalidConfigError(f"--qpos file's 'demo' must be (T, 2), got {demo.shape}")
    return q, demo


def demo_ghost(shape: str | None, demo: int | None) -> np.ndarray | None:
    """Demonstrations of ``shape`` on the board (k, 1000, 3) in metres: demo ``demo``, or all seven
    (``demo=None``); ``None`` without a shape."""
    if shape is None:
        return None
    from esl_mjx.data import lasa

    pos = np.asarray(lasa.load(shape).pos)  # (7, 1000, 2)
    return BOARD.to_board(pos if demo is None else pos[demo : demo + 1])


def _check(out, png, width, height, every, tiles, noise, view) -> None:
    if view not in VIEWS:
        raise InvalidConfigError(f"unknown --view {view!r}; valid: {', '.join(VIEWS)}")
    if not out and not png:
        raise InvalidConfigError("give --out FILE.mp4 and/or --png FILE.png")
    if out and not out.lower().endswith(".mp4"):
        raise InvalidConfigError(f"--out {out!r} must end in .mp4")
    if png and not png.lower().endswith(".png"):
        raise InvalidConfigError(f"--png {png!r} must end in .png")
    if width < 16 or height < 16 or width % 2 or height % 2:
        raise InvalidConfigError(f"--width/--height {width}x{height} must be even and >= 16")
    for flag, v in (("--every", every), ("--tiles", tiles)):
        if v < 1:
            raise InvalidConfigError(f"{flag} {v} must be >= 1")
    if not (np.isfinite(noise) and noise >= 0):
        raise InvalidConfigError(f"--noise {noise} must be finite and >= 0")


def render(*, run: str | None = None, qpos: str | None = None, grid: list[str] | None = None,
           shape: str | None = None, shapes: str | None = None, out: str | None = None, png: str | None = None,
           noise: float = 0.0, seed: int = 0, demo: int = 0, width: int = DEFAULT_SIZE[0],
           height: int = DEFAULT_SIZE[1], view: str = DEFAULT_VIEW, every: int = 4, fps: float = 25.0,
           tiles: int = 4, cols: int | None = None, points: int = 1000,
           progress: bool = True) -> tuple[dict[str, float], dict[str, Any] | None]:  # fmt: skip
    """Renders, from ``view``, the policy of run directory ``run`` on task ``shape`` (noise ``noise`` rad,
    reference demo ``demo``); or the rollouts in ``qpos`` (the first ``tiles`` per level; ghost:
    ``shape``'s 7 demos, else the file's ``demo``); or the runs of ``grid`` on batched MJX, one tile each
    (``shapes``: comma-separated, one per run; ``cols`` tiles per row, default about square; ``points``
    per drawing). Returns the rendering's stats and, for ``run``, the episode's metrics
    (:func:`tasks.policy_runner.evaluate`), for ``grid`` each tile's shape and Fréchet distance."""
    from tasks import resolve_task

    _check(out, png, width, height, every, tiles, noise, view)
    if sum(x is not None for x in (run, qpos, grid)) != 1:
        raise InvalidConfigError("give one of --run DIR, --qpos FILE.npz and --grid DIR...")
    if run is not None and shape is None:
        raise InvalidConfigError("--run needs --shape NAME")
    if cols is not None and cols < 1:
        raise InvalidConfigError(f"--cols {cols} must be >= 1")
    common = dict(png=png, width=width, height=height, camera=view, every=every, fps=fps, progress=progress)
    if grid is not None:
        return _render_grid(grid, shapes, out, noise, seed, demo, cols, points, common)
    shape = resolve_task("panda_write", shape) if shape else None
    if run is not None:
        from tasks.policy_runner import evaluate, load_run

        loaded = load_run(run)  # typed error before any compute
        episode, result = evaluate(loaded, shape, noise, seed, demo)
        return render_video(episode.qpos[None], out, ghost=demo_ghost(shape, demo), **common), result
    q, file_demo = load_qpos(qpos)
    q = q[:, :tiles]  # (levels, tiles, T, 7)
    ghost = demo_ghost(shape, None) if shape else None if file_demo is None else BOARD.to_board(file_demo)[None]
    return render_video(q.reshape(-1, *q.shape[2:]), out, ghost=ghost, cols=cols or q.shape[1], **common), None


def grid_cols(n: int) -> int:
    """Tiles per row of an about-square grid of ``n`` 4:3 tiles: ``ceil(sqrt(n))``."""
    return max(1, int(np.ceil(np.sqrt(n) - 1e-9)))


def _render_grid(grid, shapes, out, noise, seed, demo, cols, points, common) -> tuple[dict, dict]:
    """``render``'s ``grid`` branch: load and check every run, draw them all on MJX, tile."""
    import jax.numpy as jnp

    from esl_mjx.data import lasa
    from esl_mjx.data.metrics import frechet
    from tasks.grid_video import grid_rollouts, load_grid

    names = [s.strip() for s in shapes.split(",") if s.strip()] if shapes else None
    arms = load_grid(grid, names)  # every typed error before compute
    drawn = grid_rollouts(arms, noise=noise, seed=seed, demo=demo, points=points)
    refs = [np.asarray(lasa.load(a.shape).pos[demo], np.float64) for a in arms]
    result = {"tiles": [{"shape": a.shape, "run": a.run, "frechet": float(frechet(jnp.asarray(p[:k]), jnp.asarray(r)))}
                        for a, p, k, r in zip(arms, drawn["pen"], drawn["steps"], refs)]}  # fmt: skip
    ghosts = [demo_ghost(a.shape, demo) for a in arms]
    stats = render_video(drawn["qpos"], out, ghost=ghosts, cols=cols or grid_cols(len(arms)), **common)
    return stats, result
