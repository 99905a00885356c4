"""Cameras that read (a letter keeps its orientation in the image) and the grid of policies on MJX."""

import pathlib

import mujoco
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.learn.policies import init_policy
from esl_mjx.run.cli import run_cli
from esl_mjx.sim.point_writer import PointWriter
from eval import render as render_cli
from tasks.grid_video import GridArm, grid_rollouts
from tasks.physics import DEFAULT_VIEW, READABLE_VIEWS, compiled_model
from tasks.rendering import InkRenderer, ink_mask, project
from ik_paths import ik_joint_path
from tasks.rollout_video import BOARD, grid_cols

L_DEMO = np.asarray(lasa.load("LShape").pos[0], np.float64)  # (1000, 2): down the stem, then the foot right


def _angle(v, target) -> float:
    """Degrees between image directions ``v`` and ``target`` (column, row)."""
    return float(np.degrees(np.arccos(np.dot(v, target) / np.linalg.norm(v) / np.linalg.norm(target))))


def reads(view: str, width: int = 160, height: int = 120) -> dict:
    """The L's demo projected by ``view``: is it upright (first points above the last, the foot
    pointing right) and do LASA +x / +y map to image right / up (least-squares affine fit)?"""
    model = compiled_model(visual_meshes=False)
    pix = project(model, mujoco.MjData(model), view, BOARD.to_board(L_DEMO), width, height)  # (1000, 2)
    corner = int(np.argmin(L_DEMO[:, 1]))  # the bottom of the stem
    foot = pix[-1] - pix[corner]
    a = np.linalg.lstsq(np.c_[L_DEMO, np.ones(len(L_DEMO))], pix, rcond=None)[0][:2].T  # columns: d pix / d lasa
    return dict(first_above_last=bool(pix[:50, 1].mean() + 5 < pix[-50:, 1].mean()),
                foot_right=bool(foot[0] > 5 and abs(foot[0]) > 2 * abs(foot[1])),
                right_deg=_angle(a[:, 0], [1, 0]), up_deg=_angle(a[:, 1], [0, -1]), pix=pix)


@pytest.mark.parametrize("view", READABLE_VIEWS)
def test_letters_read_in_the_views_that_read(view):
    r = reads(view)
    assert r["first_above_last"] and r["foot_right"], (view, r["pix"][[0, -1]])
    assert r["right_deg"] < 20 and r["up_deg"] < 20, (r["right_deg"], r["up_deg"])  # measured: top 0.3/2.2, shoulder 11.9/1.7


def test_the_old_far_side_view_turns_letters_round():
    r = reads("far")  # the check can fail: the old default sees the L turned by a half turn
    assert not r["first_above_last"] and not r["foot_right"]
    assert r["right_deg"] > 160 and r["up_deg"] > 160, (r["right_deg"], r["up_deg"])


def test_ink_of_an_l_reads_in_the_default_view():
    """Write a coarse L (IK of every 25th demo point): the ink's top is the stroke's start, its
    right end the foot's end, and every ink pixel lies on the projected pen path."""
    board = BOARD.to_board(L_DEMO[::25])
    with InkRenderer(160, 120, DEFAULT_VIEW) as r:
        frame = r.render(ik_joint_path(board))
        pix = r.project(board)
    rows, cols = np.nonzero(ink_mask(frame))
    assert len(rows) > 40, len(rows)
    assert abs(rows.min() - pix[0, 1]) < 3 and abs(cols.max() - pix[-1, 0]) < 3, (rows.min(), cols.max(), pix[[0, -1]])
    dense = np.array([a + s * (b - a) for a, b in zip(pix[:-1], pix[1:]) for s in np.linspace(0, 1, 10)])  # (n, 2)
    ink = np.stack([cols, rows], 1).astype(float)
    assert np.mean(np.min(np.linalg.norm(ink[:, None] - dense[None], axis=-1), axis=1) < 2.5) > 0.95


def test_grid_replay_is_the_closed_loop_and_pads_short_drawings():
    """Two arms of two architectures (two programs; ESL stride 48, FF + Ens shorter) under joint noise: the
    replayed joints give back the loop's own pen trace, each arm starts on its shape's demo, and the
    shorter drawing holds its last pose."""
    arms = []
    for shape, model in (("Sshape", "esl"), ("LShape", "ff_ens")):
        demos = lasa.load(shape).pos.astype(np.float32)
        cfg = RunConfig(model=model, hidden=8, reservoir=ReservoirConfig(n_nodes=32, connectivity=0.2))
        policy, params, _ = init_policy(cfg, fit_normaliser(demos))
        arms.append(GridArm(shape, "-", policy, params))
    d = grid_rollouts(arms, noise=0.05, seed=3, points=50, writer=PointWriter())
    s0, s1 = arms[0].policy.stride, arms[1].policy.stride
    assert s1 < s0 == 48
    assert d["steps"].tolist() == [1 + 2 * 48, 1 + -(-49 // s1) * s1] and d["qpos"].shape[:2] == (2, 97)
    np.testing.assert_allclose(d["replay_pen"], d["pen"], atol=1e-5)  # the replay is the drawing
    np.testing.assert_allclose(d["qpos"], d["pen"], atol=1e-5)  # (the point writer's joints are its pen)
    for i, shape in enumerate(("Sshape", "LShape")):
        np.testing.assert_allclose(d["pen"][i, 0], lasa.load(shape).pos[0, 0], atol=1e-3)
    k = d["steps"][1]
    assert np.all(d["qpos"][1, k:] == d["qpos"][1, k - 1]) and np.abs(np.diff(d["pen"][1, :k], axis=0)).max() > 0


def test_grid_cols_is_about_square():
    assert [grid_cols(n) for n in (1, 2, 3, 4, 5, 9, 10, 30)] == [1, 2, 2, 2, 3, 3, 4, 6]


@pytest.mark.parametrize("argv,message", [
    (["--grid", "a", "b", "--shapes", "S,Omega", "--out", "g.mp4"], "unknown task 'Omega'"),
    (["--grid", "a", "--shapes", "S,L", "--out", "g.mp4"], "2 shapes for 1 --grid runs"),
    (["--grid", "/nonexistent/run", "--out", "g.mp4"], "'/nonexistent/run' does not exist"),
    (["--grid", "a", "--view", "front", "--png", "g.png"], "unknown --view 'front'"),
    (["--qpos", "q.npz", "--view", "below", "--out", "x.mp4"], "unknown --view 'below'"),
    (["--grid", "a", "--cols", "0", "--out", "g.mp4"], "--cols 0"),
])  # fmt: skip
def test_grid_and_view_user_errors_are_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_cli(render_cli.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err, err
    assert not any(pathlib.Path(tmp_path).iterdir())  # nothing written before the error


def test_default_frames_are_640x480_from_the_view_that_reads():
    import inspect

    from tasks.rollout_video import render, render_video

    for fn in (render, render_video, InkRenderer.__init__):
        p = inspect.signature(fn).parameters
        assert (p["width"].default, p["height"].default) == (640, 480), fn
    assert DEFAULT_VIEW in READABLE_VIEWS and inspect.signature(render).parameters["view"].default == DEFAULT_VIEW



def test_the_still_shows_the_finished_letters_the_last_frame_hides(tmp_path):
    """A grid still of a G and an N (IK of every 25th demo point): at least 95% of each letter's ink
    pixels show, against the same ink rendered with the arm's geoms hidden. The arm at the drawing's
    last pose (the video's last frame) hides more than that of each, so the check can fail."""
    import mediapy

    from tasks.rendering import PARKED_QPOS, tile
    from tasks.rollout_video import render_video

    w, h, shapes = 160, 120, ("GShape", "NShape")
    q = np.stack([ik_joint_path(BOARD.to_board(np.asarray(lasa.load(s).pos[0], np.float64)[::25])) for s in shapes])
    render_video(q, None, png=str(tmp_path / "grid.png"), width=w, height=h, cols=2, progress=False)
    still = mediapy.read_image(tmp_path / "grid.png")
    with InkRenderer(w, h, DEFAULT_VIEW) as r:
        last = tile([r.render(qi) for qi in q], 2)
        r.scene_option.geomgroup[1] = r.scene_option.geomgroup[2] = 0  # pen shaft, arm meshes
        ink_only = tile([r.render(qi, pose=PARKED_QPOS) for qi in q], 2)
    assert still.shape == ink_only.shape == (h, 2 * w, 3)
    for i, shape in enumerate(shapes):
        tile_ = np.s_[:, i * w : (i + 1) * w]
        expected = ink_mask(ink_only[tile_])
        assert expected.sum() > 100, (shape, expected.sum())  # measured: G 129, N 147 pixels
        shown = (ink_mask(still[tile_]) & expected).sum() / expected.sum()
        hidden_at_end = 1 - (ink_mask(last[tile_]) & expected).sum() / expected.sum()
        assert shown >= 0.95, (shape, shown)  # measured: 1.0 both
        assert hidden_at_end > 0.05, (shape, hidden_at_end)  # measured: G 0.20, N 0.67
