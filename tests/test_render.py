"""Headless rendering: frames are not blank, ink follows the pen, videos are written atomically."""

import pathlib

import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.sim.board import BoardMapping
from esl_mjx.run.cli import run_cli
from eval import render as render_cli
from tasks.board_affine import BoardAffine
from tasks.rendering import InkRenderer, ink_mask, pen_tips, tile
from tasks.rollout_video import frame_times
from tasks.video_file import VideoFile, write_png
from ik_paths import ik_joint_path

W, H = 160, 120


@pytest.fixture(scope="module")
def s_qpos():
    """Joint positions (34, 7) writing a coarse S: IK solutions of every 30th demo point."""
    return ik_joint_path(BoardAffine.from_mapping(BoardMapping()).to_board(lasa.load("S").pos[0, ::30]))


def _dense(points: np.ndarray, per_segment: int = 20) -> np.ndarray:
    """Points (n, 2) of a polyline, resampled with ``per_segment`` points per segment."""
    s = np.linspace(0, 1, per_segment, endpoint=False)[:, None]
    return np.concatenate([a + s * (b - a) for a, b in zip(points[:-1], points[1:])] + [points[-1:]])


# Share of the projected pen path covered by ink: the arm hides some of it over the shoulder
# (measured at 160x120: top 1.00, shoulder 0.88, far 1.00).
COVERAGE = {"top": 0.85, "shoulder": 0.75, "far": 0.85}


@pytest.mark.parametrize("view", sorted(COVERAGE))
def test_ink_follows_the_pen(s_qpos, view):
    with InkRenderer(W, H, view) as r:
        tips = pen_tips(r.model, s_qpos)
        frame = r.render(s_qpos)
        clean = r.render(s_qpos[:1])  # same pose family, nothing written yet
        pix = _dense(r.project(tips))  # (n, 2) column, row
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    assert frame.std() > 20 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 100  # not blank
    assert ink_mask(clean).sum() == 0  # nothing in the scene is ink-coloured but the ink
    rows, cols = np.nonzero(ink_mask(frame))
    assert len(rows) > 60, len(rows)
    ink = np.stack([cols, rows], axis=1).astype(float)
    d_ink = np.min(np.linalg.norm(ink[:, None] - pix[None], axis=-1), axis=1)
    assert np.mean(d_ink < 2.5) > 0.95, np.percentile(d_ink, [50, 95, 100])  # ink lies on the path
    d_path = np.min(np.linalg.norm(pix[:, None] - ink[None], axis=-1), axis=1)
    assert np.mean(d_path < 2.5) > COVERAGE[view], np.mean(d_path < 2.5)  # and covers it (the pen hides a bit)


def test_ink_only_where_the_pen_touches(s_qpos):
    lifted = s_qpos.copy()
    with InkRenderer(W, H) as r:
        tips = pen_tips(r.model, lifted)
        tips[:, 2] += 0.01  # 1 cm above the board: pen up
        assert ink_mask(r.render(lifted, tips=tips)).sum() == 0


def test_ghost_is_drawn_faint_not_as_ink(s_qpos):
    ghost = BoardAffine.from_mapping(BoardMapping()).to_board(lasa.load("S").pos[1])
    with InkRenderer(W, H) as r:
        plain, ghosted = r.render(s_qpos[:1]), r.render(s_qpos[:1], ghost=ghost)
    changed = np.abs(plain.astype(int) - ghosted.astype(int)).sum(-1) > 30
    assert changed.sum() > 40 and ink_mask(ghosted).sum() == 0


def test_tile_and_frame_times():
    f = np.arange(3 * 2 * 2 * 3).reshape(3, 2, 2, 3)
    t = tile(f, cols=2)
    assert t.shape == (4, 4, 3)
    np.testing.assert_array_equal(t[:2, :2], f[0])
    np.testing.assert_array_equal(t[:2, 2:], f[1])
    np.testing.assert_array_equal(t[2:, :2], f[2])
    np.testing.assert_array_equal(t[2:, 2:], 0)  # the empty fourth tile
    assert frame_times(10, 4) == [0, 4, 8, 9] and frame_times(9, 4) == [0, 4, 8]


def test_video_roundtrip_and_atomicity(tmp_path):
    import mediapy

    out = tmp_path / "v.mp4"
    with VideoFile(out, (32, 48), fps=10) as v:
        for i in range(5):
            v.add(np.full((32, 48, 3), 40 * i, np.uint8))
    video = mediapy.read_video(out)
    assert video.shape == (5, 32, 48, 3) and abs(int(video[4].mean()) - 160) < 8
    with pytest.raises(RuntimeError):
        with VideoFile(tmp_path / "w.mp4", (32, 48)) as v:
            v.add(np.zeros((32, 48, 3), np.uint8))
            raise RuntimeError("crash mid-video")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # no partial file left


def test_qpos_cli_writes_tiled_video_and_png(tmp_path, s_qpos, capsys):
    npz = tmp_path / "sim_rollouts.npz"
    # As eval.sim_replay writes it: qpos (1 level, 2 batch, 9, 7) and the demo (ghosted).
    np.savez(npz, qpos=np.stack([s_qpos[:9], s_qpos[:9]])[None], demo=lasa.load("S").pos[0])
    out, png = tmp_path / "b.mp4", tmp_path / "b.png"
    argv = ["--qpos", str(npz), "--out", str(out), "--png", str(png),
            "--width", "96", "--height", "64", "--every", "4"]
    assert run_cli(render_cli.main, argv) == 0
    import mediapy

    assert mediapy.read_video(out).shape == (3, 64, 192, 3)  # frames 0, 4, 8; two tiles side by side
    assert mediapy.read_image(png).shape == (64, 192, 3)
    assert "3 frames" in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["--run", "/nonexistent/run", "--shape", "S", "--out", "x.mp4"], "does not exist"),
    (["--run", "/tmp", "--shape", "Omega", "--out", "x.mp4"], "unknown task 'Omega'"),
    (["--qpos", "/nonexistent.npz", "--out", "x.mp4"], "does not exist"),
    (["--qpos", "q.npz", "--out", "x.avi"], "must end in .mp4"),
    (["--qpos", "q.npz", "--out", "x.mp4", "--width", "15"], "must be even"),
    (["--qpos", "q.npz"], "--out FILE.mp4"),
])  # fmt: skip
def test_cli_user_errors_are_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_cli(render_cli.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err
    assert not any(pathlib.Path(tmp_path).iterdir())  # nothing written before the error


def test_write_png_refuses_other_suffix(tmp_path):
    from esl_mjx.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match=".png"):
        write_png(tmp_path / "x.jpg", np.zeros((4, 4, 3), np.uint8))
