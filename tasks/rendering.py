"""Headless frames of the writer with ink: the pen's trace drawn on the board as it writes.

Rendering replays joint positions only (Playground style): any rollout, CPU suite or MJX
batch, reduces to ``qpos`` (T, 7); forward kinematics gives the pen tip at every step,
and every step where the tip is within ``pen_down`` metres of the board leaves ink.
The ink and the faint demonstration "ghost" are MuJoCo user geoms (flat boxes lying
on the board) appended to the ``mjvScene`` after ``update_scene``; shadows and
reflections are off (docs/environment.md, pitfall 7: ~6x faster on Mesa llvmpipe).

>>> import numpy as np, robots
>>> with InkRenderer(width=160, height=120) as r:
...     img = r.render(np.tile(robots.HOME_QPOS, (3, 1)))
>>> img.shape, img.dtype
((120, 160, 3), dtype('uint8'))
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

import robots
from esl_mjx.errors import InvalidConfigError, InvalidCurveError
from tasks.physics import CAMERAS, DEFAULT_SIZE, DEFAULT_VIEW, MAX_OFFSCREEN, compiled_model

__all__ = ["InkStyle", "InkRenderer", "PARKED_QPOS", "pen_tips", "project", "ink_mask", "tile"]

# The arm of a still: pen lifted, shoulder and elbow folded back over the base, so the finished
# letter shows whole in the views that read (where a drawing ends, the hand can cover most of a
# small letter from "top"; tests/test_render_views.py measures how much ink the still hides).
PARKED_QPOS = np.array([0.0, -1.2, 0.0, -2.8, 0.0, 1.6, 0.7854])


@dataclasses.dataclass(frozen=True)
class InkStyle:
    """Colours (RGBA in [0, 1]) and sizes (m) of the ink and the ghosted demonstration."""

    ink_rgba: tuple[float, float, float, float] = (0.85, 0.05, 0.05, 1.0)
    ghost_rgba: tuple[float, float, float, float] = (0.72, 0.82, 0.95, 1.0)  # pale; opaque is ~3x cheaper
    ink_width: float = 0.0035
    ghost_width: float = 0.006
    ink_lift: float = 0.0006  # above the board surface, against z-fighting
    ghost_lift: float = 0.0003
    pen_down: float = 0.003  # a tip closer than this to the board leaves ink
    max_segments: int = 200  # per polyline; longer ones are subsampled (each geom costs ~0.3 ms)


def pen_tips(model: mujoco.MjModel, qpos) -> np.ndarray:
    """Pen-tip world positions (T, 3) of joint trajectories ``qpos`` (T, 7) by forward kinematics."""
    q = np.asarray(qpos, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != model.nq or not np.all(np.isfinite(q)):
        raise InvalidCurveError(f"qpos must be a finite (T, {model.nq}) array, got shape {q.shape}")
    data = mujoco.MjData(model)
    site = model.site(robots.PEN_TIP_SITE).id
    out = np.empty((len(q), 3))
    for t, qt in enumerate(q):
        data.qpos[:] = qt
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[site]
    return out


def _add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba, width: float, max_segments: int) -> None:
    """Appends flat boxes (``width`` wide, 0.2 mm thick) joining consecutive rows of ``points``
    (n, 3) to ``scene``; a NaN row breaks the line. Boxes are 12 triangles (a capsule is ~900)."""
    if len(points) < 2:
        return
    step = max(1, int(np.ceil((len(points) - 1) / max_segments)))
    pts = points[::step] if (len(points) - 1) % step == 0 else np.vstack([points[::step], points[-1:]])
    a, b = pts[:-1], pts[1:]  # (k, 3) segment ends
    keep = ~(np.isnan(a).any(1) | np.isnan(b).any(1))
    a, b = a[keep], b[keep]
    if scene.ngeom + len(a) > scene.maxgeom:
        raise InvalidConfigError(f"scene holds at most {scene.maxgeom} geoms; lower InkStyle.max_segments")
    d = b - a
    length = np.linalg.norm(d[:, :2], axis=1)
    ux = np.where(length[:, None] > 1e-12, d[:, :2] / np.maximum(length, 1e-12)[:, None], [1.0, 0.0])
    color = np.asarray(rgba, dtype=np.float32)
    for i in range(len(a)):
        c, s_ = ux[i]
        mat = np.array([c, -s_, 0.0, s_, c, 0.0, 0.0, 0.0, 1.0])  # x along the segment
        size = np.array([0.5 * length[i] + 0.5 * width, 0.5 * width, 0.0001])
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, size, 0.5 * (a[i] + b[i]), mat, color)
        scene.ngeom += 1


class InkRenderer:
    """A ``mujoco.Renderer`` of the writer scene that draws ink; use as a context manager.

    Args:
      width, height: image size in pixels (at most ``MAX_OFFSCREEN``).
      camera: one of ``tasks.physics.CAMERAS`` (``"top"``, ``"shoulder"``, ``"side"``, ``"far"``)
        or the scene's own ``"board_cam"``; ``"top"`` and ``"shoulder"`` show letters as written.
      style: ink colours and sizes.
      board_height: z of the board surface (m).
    """

    def __init__(self, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1], camera: str = DEFAULT_VIEW,
                 style: InkStyle | None = None, board_height: float = robots.BOARD_HEIGHT):  # fmt: skip
        if not (0 < int(width) <= MAX_OFFSCREEN[0] and 0 < int(height) <= MAX_OFFSCREEN[1]):
            raise InvalidConfigError(
                f"render size {width}x{height} must be within 1..{MAX_OFFSCREEN[0]}x{MAX_OFFSCREEN[1]}"
            )
        valid = (*CAMERAS, "board_cam")
        if camera not in valid:
            raise InvalidConfigError(f"unknown camera {camera!r}; valid: {', '.join(valid)}")
        self.model = compiled_model(visual_meshes=True)
        self.camera, self.width, self.height = camera, int(width), int(height)
        self.style = style or InkStyle()
        self.board_height = float(board_height)
        self.data = mujoco.MjData(self.model)
        # What the scene shows (geom groups: 0 board, floor and pen tip, 1 pen shaft, 2 the arm's meshes).
        self.scene_option = mujoco.MjvOption()
        max_geom = 2 * self.style.max_segments + 500  # the scene's own ~70 geoms, ghost, ink
        self._renderer = mujoco.Renderer(self.model, self.height, self.width, max_geom=max_geom)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False

    def __enter__(self) -> InkRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Frees the GL context (``mujoco.Renderer`` must be closed explicitly)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def on_board(self, points, lift: float = 0.0) -> np.ndarray:
        """World points (n, 3) -> the same points lying ``lift`` m above the board."""
        p = np.array(points, dtype=np.float64, copy=True).reshape(-1, 3)
        p[:, 2] = self.board_height + lift
        return p

    def ink(self, tips: np.ndarray) -> np.ndarray:
        """Ink polyline (n, 3) of pen tips (n, 3): on the board where the pen is down, NaN elsewhere."""
        ink = self.on_board(tips, self.style.ink_lift)
        ink[np.abs(tips[:, 2] - self.board_height) > self.style.pen_down] = np.nan
        return ink

    def render(self, qpos_history, ghost=None, tips=None, pose=None) -> np.ndarray:
        """The frame (H, W, 3) uint8 of the arm at ``qpos_history[-1]`` with the ink of the whole history.

        Args:
          qpos_history: (t, 7) joint positions written so far (last row: current pose).
          ghost: optional (m, 3) world points of the demonstration, or (k, m, 3) several
            demonstrations (sharing ``max_segments``), drawn faint.
          tips: optional precomputed pen tips (t, 3) of ``qpos_history`` (saves FK).
          pose: optional joints (7,) the arm is shown at instead of the last row (a still's
            :data:`PARKED_QPOS`).
        """
        q = np.asarray(qpos_history, dtype=np.float64)
        tips = pen_tips(self.model, q) if tips is None else np.asarray(tips, dtype=np.float64)
        self.data.qpos[:] = q[-1] if pose is None else np.asarray(pose, dtype=np.float64)
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self.camera, scene_option=self.scene_option)
        s = self.style
        ghosts = np.zeros((0, 0, 3)) if ghost is None else np.asarray(ghost, dtype=np.float64)
        ghosts = ghosts[None] if ghosts.ndim == 2 else ghosts  # (k, m, 3)
        for g in ghosts:
            per_line = max(2, s.max_segments // len(ghosts))
            _add_polyline(self._renderer.scene, self.on_board(g, s.ghost_lift), s.ghost_rgba, s.ghost_width, per_line)
        _add_polyline(self._renderer.scene, self.ink(tips), s.ink_rgba, s.ink_width, s.max_segments)
        return self._renderer.render().copy()

    def project(self, points) -> np.ndarray:
        """Pixel coordinates (n, 2) as (column, row) of world points (n, 3) in this camera."""
        return project(self.model, self.data, self.camera, points, self.width, self.height)


def project(model: mujoco.MjModel, data: mujoco.MjData, camera: str, points, width: int, height: int) -> np.ndarray:
    """Pinhole projection of world points (n, 3) to (column, row) pixels (n, 2) of a named camera."""
    cam = model.camera(camera).id
    mujoco.mj_kinematics(model, data)  # body poses of the current qpos, then
    mujoco.mj_camlight(model, data)  # the camera poses (mj_kinematics alone leaves them unset)
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
    local = (np.asarray(points, dtype=np.float64).reshape(-1, 3) - data.cam_xpos[cam]) @ rot  # (n, 3)
    f = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    depth = -local[:, 2]
    return np.stack([width / 2 + f * local[:, 0] / depth, height / 2 - f * local[:, 1] / depth], axis=-1)


def ink_mask(image: np.ndarray) -> np.ndarray:
    """Pixels (H, W) bool of the default ink's red (antialiased edges included): red exceeds
    green and blue by > 40 levels. Nothing else in the scene (white board, grey arm, blue
    pen, pale-blue ghost, grey floor) passes."""
    im = np.asarray(image, dtype=np.int32)
    r, g, b = im[..., 0], im[..., 1], im[..., 2]
    return (r > 100) & (r - np.maximum(g, b) > 40)


def tile(frames, cols: int) -> np.ndarray:
    """Tiles equal-sized frames (n, H, W, 3) row-major into a (rows*H, cols*W, 3) mosaic."""
    f = np.asarray(frames)
    n, h, w, c = f.shape
    rows = -(-n // cols)
    pad = np.zeros((rows * cols - n, h, w, c), dtype=f.dtype)
    grid = np.concatenate([f, pad]).reshape(rows, cols, h, w, c)
    return grid.transpose(0, 2, 1, 3, 4).reshape(rows * h, cols * w, c)
