"""Atomic video and picture files: frames stream to a temporary name, then one rename.

Videos are H.264 mp4 through ``mediapy`` with the ``ffmpeg`` that ``imageio-ffmpeg``
(pinned 0.6.0) ships, so no system ffmpeg is needed. A crash or Ctrl-C mid-video leaves
no partial file under the final name (``esl_mjx.run.atomic_write.atomic_path``).

>>> import numpy as np, pathlib, tempfile
>>> out = pathlib.Path(tempfile.mkdtemp()) / "v.mp4"
>>> with VideoFile(out, (32, 48), fps=10) as v:
...     for _ in range(3):
...         v.add(np.zeros((32, 48, 3), np.uint8))
>>> out.stat().st_size > 0, v.frames
(True, 3)
"""

from __future__ import annotations

import contextlib
import os
import pathlib

import numpy as np

from esl_mjx.run.atomic_write import atomic_path
from esl_mjx.errors import InvalidConfigError

__all__ = ["VideoFile", "write_png"]


def _mediapy():
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy


def _check_suffix(path: pathlib.Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise InvalidConfigError(f"output {str(path)!r} must end in {suffix}")


class VideoFile:
    """Context manager writing frames (H, W, 3) uint8 to ``path`` (.mp4) atomically.

    Args:
      path: final file name (``.mp4``).
      shape: (height, width) of every frame; H.264 needs both even.
      fps: frames per second.
    """

    def __init__(self, path: str | os.PathLike, shape: tuple[int, int], fps: float = 25.0):
        self.path = pathlib.Path(path)
        _check_suffix(self.path, ".mp4")
        if shape[0] % 2 or shape[1] % 2 or min(shape) < 2:
            raise InvalidConfigError(f"video frame size {shape[1]}x{shape[0]} must be even in both sides")
        if not fps > 0:
            raise InvalidConfigError(f"fps={fps!r} must be > 0")
        self.shape, self.fps, self.frames = (int(shape[0]), int(shape[1])), float(fps), 0
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> VideoFile:
        tmp = self._stack.enter_context(atomic_path(self.path, suffix=".mp4"))
        self._writer = self._stack.enter_context(_mediapy().VideoWriter(tmp, self.shape, fps=self.fps))
        return self

    def add(self, frame: np.ndarray) -> None:
        """Appends one frame (H, W, 3) uint8 of the declared shape."""
        if frame.shape != (*self.shape, 3):
            raise InvalidConfigError(f"frame shape {frame.shape} differs from the video's {(*self.shape, 3)}")
        self._writer.add_image(frame)
        self.frames += 1

    def __exit__(self, *exc) -> bool:
        return self._stack.__exit__(*exc)


def write_png(path: str | os.PathLike, image: np.ndarray) -> pathlib.Path:
    """Writes ``image`` (H, W, 3) uint8 to ``path`` (.png) atomically."""
    p = pathlib.Path(path)
    _check_suffix(p, ".png")
    with atomic_path(p, suffix=".png") as tmp:
        _mediapy().write_image(tmp, np.asarray(image))
    return p
