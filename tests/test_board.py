"""BoardMapping: inverse, aspect ratio, handedness, region fitting, typed errors."""

import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import InvalidConfigError, InvalidCurveError, UnreachableTargetError


def test_default_region_and_scale():
    bm = BoardMapping()
    assert bm.scale == pytest.approx(0.003)
    corners = np.array([[-50.0, -50.0], [50.0, 50.0], [-50.0, 50.0], [50.0, -50.0]])
    b = np.asarray(bm.to_board(corners))
    np.testing.assert_allclose(b[:, 2], bm.board_height)
    # LASA up (+y) is away from the robot (+x), LASA right (+x) is the robot's right (-y).
    np.testing.assert_allclose(b[1, :2], [0.6, 0.0 - 0.15], atol=1e-6)
    np.testing.assert_allclose(b[0, :2], [0.3, 0.15], atol=1e-6)
    assert bm.x_range == (0.3, 0.6) and bm.y_range == (-0.3, 0.3)


def test_inverse_on_all_paper_shapes():
    bm = BoardMapping(pen_height=0.002, origin=(0.4, 0.05))
    for shape in lasa.load_all(lasa.PAPER_SHAPES):
        p = shape.pos.reshape(-1, 2)
        np.testing.assert_allclose(np.asarray(bm.to_lasa(bm.to_board(p))), p, atol=2e-4)
        np.testing.assert_allclose(np.asarray(bm.to_board(p))[:, 2], bm.board_height + 0.002, atol=1e-6)


def test_similarity_keeps_distances_and_orientation():
    bm = BoardMapping(x_range=(0.3, 0.5), y_range=(-0.1, 0.3))
    rng = np.random.default_rng(0)
    p, q = rng.uniform(-40, 40, (2, 50, 2))
    bp, bq = np.asarray(bm.to_board(p))[:, :2], np.asarray(bm.to_board(q))[:, :2]
    np.testing.assert_allclose(np.linalg.norm(bp - bq, axis=1), bm.scale * np.linalg.norm(p - q, axis=1), rtol=1e-4)
    # A proper rotation: the signed area (cross product) keeps its sign.
    cross = lambda a, b, c: (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
    tri = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert cross(*tri) > 0 and cross(*np.asarray(bm.to_board(tri))[:, :2]) > 0
    assert bm.scale == pytest.approx(min(0.2 / 100, 0.4 / 100))


def test_fit_puts_every_point_on_the_board():
    pos = lasa.load("Worm").pos
    bm = BoardMapping.fit(pos, margin=0.05)
    assert bool(np.all(np.asarray(bm.contains(pos.reshape(-1, 2)))))
    b = np.asarray(bm.to_board(pos.reshape(-1, 2)))
    span = max(np.ptp(b[:, 0]) / 0.3, np.ptp(b[:, 1]) / 0.6)
    assert 0.85 < span <= 1.0  # fills the region along its limiting axis


def test_check_raises_typed_errors_with_the_bad_value():
    bm = BoardMapping()
    bm.check(np.zeros((10, 2)))
    with pytest.raises(InvalidCurveError, match="non-finite waypoint at index"):
        bm.check(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(UnreachableTargetError, match=r"\[0.0, 80.0\]"):
        bm.check(np.array([[0.0, 0.0], [0.0, 80.0]]))  # 0.69 m forward, past x = 0.6
    with pytest.raises(InvalidCurveError, match="shape"):
        bm.check(np.zeros((4, 3)))


@pytest.mark.parametrize(
    "kwargs",
    [dict(x_range=(0.6, 0.3)), dict(lasa_x_range=(0.0, 0.0)), dict(origin=(np.nan, 0.0)), dict(pen_height=np.inf)],
)
def test_invalid_config(kwargs):
    with pytest.raises(InvalidConfigError):
        BoardMapping(**kwargs)
