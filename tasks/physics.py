"""The writer scene as a dm_control ``Physics``: named accessors for the pen and the arm.

The scene is the sim engineer's (``robots.build_spec``): Panda, pen, board. We only add
the cameras of :data:`CAMERAS` for rendering. Compiling the scene with its visual meshes
takes ~1.6 s, so the compiled ``MjModel`` is cached per configuration and every
environment gets its own copy (``Physics`` never shares mutable state between episodes).

>>> p = WriterPhysics.create(visual_meshes=False)
>>> p.joint_positions().shape, p.pen_tip().shape
((7,), (3,))
"""

from __future__ import annotations

import copy
import functools
from typing import NamedTuple

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper

import robots
from esl_mjx.errors import MenagerieModelMissingError
from robots.errors import RobotModelError

__all__ = ["WriterPhysics", "Camera", "CAMERAS", "VIEWS", "READABLE_VIEWS", "DEFAULT_VIEW", "DEFAULT_SIZE",
           "compiled_model"]


class Camera(NamedTuple):
    """A fixed camera: position and look-at point (m), image-up hint, vertical field of view (deg)."""

    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fovy: float


# The board maps LASA +y to world +x (away from the robot) and LASA +x to world -y
# (esl_mjx.sim.board). A letter reads when world +x is image-up and world -y image-right: the
# cameras that read take +x as their up hint and look from above. The Panda reaches from -x and
# its elbow bulges to +y, so "top" leans 30 deg past vertical towards the far side (the hand's
# occlusion falls behind the pen, towards the robot) and "shoulder" looks over the robot's right.
_BOARD_UP = (1.0, 0.0, 0.0)
CAMERAS: dict[str, Camera] = {
    "top": Camera((1.10, 0.0, 1.37), (0.455, 0.0, robots.BOARD_HEIGHT), _BOARD_UP, 20.0),
    "shoulder": Camera((0.15, -0.45, 0.95), (0.46, 0.0, robots.BOARD_HEIGHT), _BOARD_UP, 40.0),
    "side": Camera((0.45, 0.95, 0.60), (0.45, 0.0, robots.BOARD_HEIGHT), (0.0, 0.0, 1.0), 45.0),  # pen height
    # The old default, from the board's far side back at the robot: a letter is seen turned by a
    # half turn (LASA "up" is image-down). Kept as the view that does not read (tests).
    "far": Camera((0.85, 0.0, 0.72), (0.43, 0.0, robots.BOARD_HEIGHT), (0.0, 0.0, 1.0), 45.0),
}
VIEWS = ("shoulder", "top", "side")  # the views ``eval.render --view`` offers
READABLE_VIEWS = ("shoulder", "top")  # where every letter reads as written
DEFAULT_VIEW = "top"  # the largest letter, least hidden by the arm
DEFAULT_SIZE = (640, 480)  # (width, height) of a rendered view
MAX_OFFSCREEN = (1920, 1080)  # largest render size (width, height) the model allows


def _xyaxes(pos, target, up_hint) -> list[float]:
    """Camera x (right) and y (up) axes looking from ``pos`` at ``target``."""
    forward = np.asarray(target, float) - np.asarray(pos, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up_hint, float))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return [*right.tolist(), *up.tolist()]


@functools.cache
def compiled_model(visual_meshes: bool = True, contacts: bool = False) -> mujoco.MjModel:
    """The writer scene plus :data:`CAMERAS`, compiled once per configuration (do not mutate).

    A missing Menagerie model is esl_mjx's :class:`~esl_mjx.errors.MenagerieModelMissingError`
    (``robots`` raises its own type; the command lines catch esl_mjx's).
    """
    try:
        spec = robots.build_spec(visual_meshes=visual_meshes, contacts=contacts)
    except RobotModelError as e:
        raise MenagerieModelMissingError(str(e)) from e
    for name, c in CAMERAS.items():
        spec.worldbody.add_camera(name=name, pos=list(c.pos), xyaxes=_xyaxes(c.pos, c.target, c.up), fovy=c.fovy)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = MAX_OFFSCREEN
    spec.visual.quality.shadowsize = 0  # no shadow map: ~6x faster on llvmpipe
    return spec.compile()


class WriterPhysics(dm_mujoco.Physics):
    """``Physics`` of the writer scene with named accessors (metres, radians)."""

    @classmethod
    def create(cls, visual_meshes: bool = True, contacts: bool = False) -> WriterPhysics:
        """A fresh physics on a private copy of the cached compiled model."""
        model = copy.copy(compiled_model(visual_meshes, contacts))
        return cls.from_model(wrapper.MjModel(model))

    def joint_positions(self) -> np.ndarray:
        """Arm joint angles (7,) in radians."""
        return self.named.data.qpos[list(robots.ARM_JOINTS)].copy()

    def joint_velocities(self) -> np.ndarray:
        """Arm joint velocities (7,) in rad/s."""
        return self.named.data.qvel[list(robots.ARM_JOINTS)].copy()

    def pen_tip(self) -> np.ndarray:
        """World position (3,) of the pen-tip site."""
        return self.named.data.site_xpos[robots.PEN_TIP_SITE].copy()

    def pen_height(self, board_height: float = robots.BOARD_HEIGHT) -> float:
        """Height of the pen tip above the board surface (m; negative: pressed in)."""
        return float(self.named.data.site_xpos[robots.PEN_TIP_SITE][2] - board_height)

    def ctrl_range(self) -> np.ndarray:
        """Actuator position-target bounds (7, 2) in radians."""
        return self.named.model.actuator_ctrlrange[list(robots.ACTUATORS)].copy()

    def set_arm(self, qpos, ctrl=None) -> None:
        """Puts the arm at ``qpos`` (7,) at rest, servo targets ``ctrl`` (default ``qpos``)."""
        q = np.asarray(qpos, dtype=np.float64)
        self.named.data.qpos[list(robots.ARM_JOINTS)] = q
        self.named.data.qvel[list(robots.ARM_JOINTS)] = 0.0
        self.named.data.ctrl[list(robots.ACTUATORS)] = q if ctrl is None else np.asarray(ctrl, float)
