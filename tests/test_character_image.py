"""Character images: rasteriser vs a brute-force loop, caching, the PNG grid, bad input."""

import math

import imageio.v3 as iio
import numpy as np
import pytest

from esl_mjx.data import character_image as ci
from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError, InvalidCurveError, InvalidImageError, UnknownShapeError


def _brute_force(points, size, sigma, margin):
    """Pixel by pixel, point by point, in plain Python floats."""
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    extent = max(max(xs) - min(xs), max(ys) - min(ys))
    scale = (size - 1 - 2 * margin) / extent
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    img = [[0.0] * size for _ in range(size)]
    for r in range(size):
        for c in range(size):
            best = 0.0
            for x, y in points:
                pc = (x - cx) * scale + (size - 1) / 2
                pr = (size - 1) / 2 - (y - cy) * scale
                best = max(best, math.exp(-((c - pc) ** 2 + (r - pr) ** 2) / (2 * sigma**2)))
            img[r][c] = best
    return np.array(img)


def test_rasterise_matches_brute_force():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-30, 40, size=(25, 2))
    fast = ci.rasterise(pts, size=16, sigma=1.3, margin=2)
    ref = _brute_force(pts.tolist(), 16, 1.3, 2)
    np.testing.assert_allclose(fast, ref, atol=1e-6)
    assert fast.dtype == np.float32 and 0.1 < fast.mean() < 0.9


def test_geometry_corners_and_flip():
    # Square corners land on the margin pixels; +y is the top row.
    pts = np.array([[0.0, 0.0], [10.0, 10.0]])
    img = ci.rasterise(pts, size=8, sigma=0.5, margin=1)
    assert img[1, 6] == pytest.approx(1.0) and img[6, 1] == pytest.approx(1.0)  # (10,10) top right
    assert img[1, 1] == pytest.approx(math.exp(-25 / 0.5), abs=1e-12)  # 5 px from both points


def test_character_image_is_deterministic_and_disk_cached(tmp_path):
    a = ci.character_image("S", size=32, cache_dir=tmp_path)
    files = list(tmp_path.iterdir())
    assert [f.name for f in files] == ["Sshape_32_1_4.npz"]
    with np.load(files[0]) as f:
        np.testing.assert_array_equal(f["image"], a)
    ref = ci.rasterise(lasa.load("Sshape").pos.reshape(-1, 2), size=32)
    np.testing.assert_array_equal(a, ref)
    assert ci.character_image("sshape", size=32) is ci.character_image("S", size=32)  # in-memory
    assert not a.flags.writeable
    # The full-size image: ink covers a minority of pixels, the extreme points hit 1.
    full = ci.character_image("S")
    assert full.shape == (64, 64) and full.max() == pytest.approx(1.0) and 0.05 < (full > 0.5).mean() < 0.4


def test_character_images_stack_and_check():
    imgs = ci.character_images(["C", "L"], size=16)
    assert imgs.shape == (2, 16, 16, 1)
    assert ci.check_images(imgs, 16) is not None
    assert not np.array_equal(imgs[0], imgs[1])


def test_png_grid_round_trip(tmp_path):
    path = tmp_path / "grid.png"
    grid = ci.write_image_grid(path, names=["C", "G", "J"], size=16, columns=2)
    assert grid.shape == (2 * 18 + 2, 2 * 18 + 2)
    back = iio.imread(path)
    np.testing.assert_array_equal(back, grid)
    img_c = ci.character_image("C", size=16)
    np.testing.assert_array_equal(back[2:18, 2:18], np.round(255 * (1 - img_c)).astype(np.uint8))
    assert (back[20:, 20:] == 128).all()  # the empty fourth cell is padding grey
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png"]  # no temp file left


@pytest.mark.parametrize("bad", [np.zeros((2, 32, 32, 1)), np.zeros((2, 64, 64)), np.zeros((64, 64, 1))])
def test_wrong_image_size_is_refused(bad):
    with pytest.raises(InvalidImageError, match=str(bad.shape).replace("(", r"\(").replace(")", r"\)")):
        ci.check_images(bad, 64)


def test_bad_inputs():
    with pytest.raises(UnknownShapeError, match="Q"):
        ci.character_image("Q")
    with pytest.raises(InvalidConfigError, match="-1"):
        ci.rasterise(np.ones((3, 2)), sigma=-1.0)
    with pytest.raises(InvalidCurveError, match="coincide"):
        ci.rasterise(np.ones((3, 2)))
    with pytest.raises(InvalidImageError, match="NaN"):
        ci.check_images(np.full((1, 8, 8, 1), np.nan), 8)
