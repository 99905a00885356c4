"""The task-conditioning input of the multi-task model: an image of each character.

Each LASA shape is drawn from its own demonstrations: every recorded point of every demo
is splatted as an isotropic Gaussian of width ``sigma`` pixels onto a ``size × size`` grid,
and overlapping splats are composited by their maximum, so a pixel holds
``max_k exp(-|c - q_k|² / (2 σ²))`` in [0, 1] (anti-aliased, no matplotlib, deterministic).
The demos' bounding box is fitted into the grid with ``margin`` pixels to spare and the
aspect ratio kept; image rows grow downwards, so dataset ``y`` is flipped (row 0 = top).

Images are cached in memory per ``(shape, size, sigma, margin)`` and, when a cache folder
is given, as ``<dir>/<shape>_<size>_<sigma>_<margin>.npz`` written atomically.

>>> img = character_image("S", size=32)
>>> img.shape, img.dtype, 0.99 < float(img.max()) <= 1.0, float(img.min()) >= 0.0
((32, 32), dtype('float32'), True, True)
"""

from __future__ import annotations

import functools
import os
import pathlib

import numpy as np
from scipy.spatial import cKDTree

from esl_mjx.run import atomic_write
from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError, InvalidCurveError, InvalidImageError

__all__ = [
    "IMAGE_SIZE",
    "rasterise",
    "character_image",
    "character_images",
    "check_images",
    "image_grid",
    "write_image_grid",
]

IMAGE_SIZE: int = 64  # pixels per side of the conditioning image
_SIGMA: float = 1.0  # Gaussian splat width, in pixels
_MARGIN: int = 4  # free pixels between the character's bounding box and the border


def _check_params(size: int, sigma: float, margin: int) -> None:
    if not isinstance(size, (int, np.integer)) or size < 4:
        raise InvalidConfigError(f"image size must be an integer >= 4, got {size!r}")
    if not (isinstance(sigma, (int, float)) and np.isfinite(sigma) and sigma > 0):
        raise InvalidConfigError(f"splat width sigma must be a finite number > 0, got {sigma!r}")
    if not isinstance(margin, (int, np.integer)) or not 0 <= margin < size // 2 - 1:
        raise InvalidConfigError(f"margin must be an integer in [0, {size // 2 - 1}), got {margin!r}")


def to_pixels(points: np.ndarray, size: int, margin: int) -> np.ndarray:
    """Maps points (n, 2) in any units to (column, row) pixel coordinates (n, 2), aspect kept."""
    lo, hi = points.min(0), points.max(0)
    extent = float(np.max(hi - lo))
    if not extent > 0:
        raise InvalidCurveError(f"all points coincide at {lo.tolist()}: cannot rasterise")
    span = size - 1 - 2 * margin  # pixel centres 0 .. size-1
    scale = span / extent
    centre = (lo + hi) / 2
    col = (points[:, 0] - centre[0]) * scale + (size - 1) / 2
    row = (size - 1) / 2 - (points[:, 1] - centre[1]) * scale  # y up -> row down
    return np.stack([col, row], axis=1)


def rasterise(points: np.ndarray, size: int = IMAGE_SIZE, sigma: float = _SIGMA,
              margin: int = _MARGIN) -> np.ndarray:
    """Max-composited Gaussian splats of ``points`` (n, 2) on a (size, size) float32 grid."""
    _check_params(size, sigma, margin)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 1:
        raise InvalidCurveError(f"points must have shape (n, 2), got {points.shape}")
    if not np.isfinite(points).all():
        raise InvalidCurveError("points contain NaN or infinite values")
    q = to_pixels(points, size, margin)  # (n, 2) as (col, row)
    rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    centres = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(np.float64)  # (P, 2)
    d, _ = cKDTree(q).query(centres, k=1)  # (P,) distance to the nearest point, exact
    out = np.exp(-(d**2) / (2 * sigma**2))  # max_k exp(-d_k²/2σ²) = exp(-min_k d_k²/2σ²)
    return out.reshape(size, size).astype(np.float32)


def _cache_file(cache_dir: str | os.PathLike, name: str, size: int, sigma: float, margin: int) -> pathlib.Path:
    return pathlib.Path(cache_dir) / f"{name}_{size}_{sigma:g}_{margin}.npz"


@functools.cache
def _image_cached(name: str, size: int, sigma: float, margin: int, cache_dir: str | None) -> np.ndarray:
    path = _cache_file(cache_dir, name, size, sigma, margin) if cache_dir else None
    if path is not None and path.is_file():
        with np.load(path) as f:
            img = np.asarray(f["image"], np.float32)
    else:
        pos = lasa.load(name).pos  # (7, 1000, 2)
        img = rasterise(pos.reshape(-1, 2), size, sigma, margin)
        if path is not None:
            atomic_write.write_npz(path, image=img)
    img.setflags(write=False)  # shared cached copy
    return img


def character_image(name: str, size: int = IMAGE_SIZE, sigma: float = _SIGMA, margin: int = _MARGIN,
                    cache_dir: str | os.PathLike | None = None) -> np.ndarray:
    """The (size, size) image of shape ``name`` (any alias), read-only, cached."""
    _check_params(size, sigma, margin)
    return _image_cached(lasa.resolve_name(name), int(size), float(sigma), int(margin),
                         str(cache_dir) if cache_dir is not None else None)


def character_images(names, size: int = IMAGE_SIZE, **kwargs) -> np.ndarray:
    """Images of several shapes stacked with a channel axis: (S, size, size, 1) float32."""
    return np.stack([character_image(n, size, **kwargs) for n in names])[..., None]


def check_images(images, size: int = IMAGE_SIZE) -> np.ndarray:
    """Returns ``images`` as (S, size, size, 1) float32, or raises :class:`InvalidImageError`."""
    a = np.asarray(images)
    if a.dtype == object or not np.issubdtype(a.dtype, np.number):
        raise InvalidImageError(f"images must be numeric, got dtype {a.dtype}")
    if a.ndim != 4 or a.shape[1:] != (size, size, 1):
        raise InvalidImageError(f"images must have shape (S, {size}, {size}, 1), got {a.shape}")
    if not np.isfinite(a).all():
        raise InvalidImageError("images contain NaN or infinite pixels")
    return a.astype(np.float32)


def image_grid(images: np.ndarray, columns: int = 10, pad: int = 2) -> np.ndarray:
    """Tiles images (S, H, W) into one uint8 (rows·(H+pad)+pad, cols·(W+pad)+pad) picture.

    Ink is dark on white (255 · (1 - value)); padding is mid-grey (128).
    """
    a = np.asarray(images, np.float64)
    if a.ndim == 4 and a.shape[-1] == 1:
        a = a[..., 0]
    if a.ndim != 3 or a.shape[0] < 1:
        raise InvalidImageError(f"images must have shape (S, H, W) or (S, H, W, 1), got {a.shape}")
    if not isinstance(columns, (int, np.integer)) or columns < 1:
        raise InvalidConfigError(f"columns must be an integer >= 1, got {columns!r}")
    s, h, w = a.shape
    cols = min(columns, s)
    rows = -(-s // cols)
    grid = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad), 128, np.uint8)
    for i in range(s):
        r, c = divmod(i, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        grid[y : y + h, x : x + w] = np.round(255 * (1 - np.clip(a[i], 0, 1))).astype(np.uint8)
    return grid


def write_image_grid(path: str | os.PathLike, names=lasa.SHAPES, size: int = IMAGE_SIZE,
                     columns: int = 10, **kwargs) -> np.ndarray:
    """Writes the images of ``names`` as one PNG grid at ``path`` (atomically); returns the grid."""
    import imageio.v3 as iio  # only needed for the PNG

    grid = image_grid(character_images(names, size, **kwargs), columns)
    with atomic_write.atomic_path(path, suffix=".png") as tmp:
        iio.imwrite(tmp, grid, extension=".png")
    return grid
