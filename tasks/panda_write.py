"""Domain ``panda_write``: a simulated Panda writes one LASA shape on a board.

One task per LASA shape (30), registered in ``SUITE`` with tags ``single_stroke`` (every
shape but the four ``Multi_Models_*``), ``multi_model`` (those four) and ``paper`` (the
authors' ten letters). Each episode draws one demonstration (``demo``, or one picked with
the task's seeded ``random``) as the reference path, solves IK so the pen starts on its
first point, and lasts until the drawing time is up: one control step of 10 ms per LASA
point, 999 steps for a 1000-point demonstration (``time_limit`` shortens it).

Actions (``action_space``):
  ``"joint"``: position targets (7,) rad for the arm's servos, bounded by the ctrlrange.
  ``"pen"``: the next pen waypoint (2,) in LASA units, bounded by the board mapping's
    LASA box; mink IK (``ik_iterations`` steps, warm-started) turns it into targets.
Out-of-bounds actions are clipped to the spec's bounds; a wrong shape or a non-finite
entry raises :class:`~esl_mjx.errors.InvalidActionError`. Optional Gaussian joint noise
(``joint_noise`` rad, from the task's ``random``) perturbs the targets every step.

Observations: ``joint_positions`` (7,), ``joint_velocities`` (7,), ``pen_position`` (2,)
(the pen tip on the board, LASA units), ``pen_height`` (1,) m above the board,
``reference`` (lookahead, 2) the next reference waypoints, ``progress`` (1,) in [0, 1].
Reward in [0, 1]: a Gaussian tolerance of the pen's distance to the reference path
(1 within ``path_tolerance`` LASA units, 0.1 at ``path_margin`` further), times a
tolerance of the pen's height (1 within 2 mm of the surface).
"""

from __future__ import annotations

import collections
import math

import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers, rewards
from dm_env import specs

import robots
from esl_mjx.data import lasa
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import InvalidActionError, InvalidConfigError
from tasks.board_affine import BoardAffine
from tasks.physics import WriterPhysics

__all__ = ["SUITE", "PandaWrite", "Physics", "CONTROL_TIMESTEP", "ACTION_SPACES", "TASK_KWARGS"]

SUITE = containers.TaggedTasks()
Physics = WriterPhysics
CONTROL_TIMESTEP = 0.01  # s per LASA point (as esl_mjx.sim.writer)
ACTION_SPACES = ("joint", "pen")
TASK_KWARGS = (
    "action_space", "demo", "time_limit", "joint_noise", "lookahead", "ik_iterations",
    "mapping", "path_tolerance", "path_margin", "visual_meshes", "random", "environment_kwargs",
)  # fmt: skip
_HEIGHT_TOLERANCE, _HEIGHT_MARGIN = 0.002, 0.01  # m


class PandaWrite(base.Task):
    """Write the LASA shape ``shape`` (see the module docstring for every argument)."""

    def __init__(
        self, shape: str, *, action_space: str = "joint", demo: int | None = None,
        time_limit: float | None = None, joint_noise: float = 0.0, lookahead: int = 8,
        ik_iterations: int = 2, mapping: BoardMapping | None = None,
        path_tolerance: float = 0.5, path_margin: float = 5.0, random=None,
    ):  # fmt: skip
        self.shape = lasa.resolve_name(shape)
        self._demos = np.asarray(lasa.load(self.shape).pos, dtype=np.float64)  # (7, 1000, 2)
        n_demos, n_points = self._demos.shape[:2]
        if action_space not in ACTION_SPACES:
            raise InvalidConfigError(f"action_space={action_space!r}; valid: {', '.join(ACTION_SPACES)}")
        if demo is not None and (not isinstance(demo, (int, np.integer)) or not 0 <= demo < n_demos):
            raise InvalidConfigError(f"demo={demo!r} must be None or an integer in [0, {n_demos})")
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit >= CONTROL_TIMESTEP):
            raise InvalidConfigError(f"time_limit={time_limit!r} must be finite and >= {CONTROL_TIMESTEP} s")
        for name, value in (("joint_noise", joint_noise), ("path_tolerance", path_tolerance)):
            if not (math.isfinite(value) and value >= 0):
                raise InvalidConfigError(f"{name}={value!r} must be finite and >= 0")
        if not (math.isfinite(path_margin) and path_margin > 0):
            raise InvalidConfigError(f"path_margin={path_margin!r} must be finite and > 0")
        for name, value in (("lookahead", lookahead), ("ik_iterations", ik_iterations)):
            if not isinstance(value, int) or value < 1:
                raise InvalidConfigError(f"{name}={value!r} must be an integer >= 1")
        self.action_space = action_space
        self.demo = demo
        self.n_steps = n_points - 1 if time_limit is None else int(round(time_limit / CONTROL_TIMESTEP))
        self.joint_noise, self.lookahead, self.ik_iterations = float(joint_noise), lookahead, ik_iterations
        self.mapping = mapping or BoardMapping()
        self.board = BoardAffine.from_mapping(self.mapping)
        self.path_tolerance, self.path_margin = float(path_tolerance), float(path_margin)
        self.reference = self._demos[0]  # (1000, 2), replaced at every episode
        self._ik = None
        self._q_ik = robots.HOME_QPOS.copy()
        super().__init__(random=random)

    @property
    def control_timestep(self) -> float:
        return CONTROL_TIMESTEP

    def step_index(self, physics: WriterPhysics) -> int:
        """Control steps taken in this episode (from the simulation clock)."""
        return int(round(physics.time() / CONTROL_TIMESTEP))

    def _mink(self, physics: WriterPhysics):
        if self._ik is None or self._ik.model is not physics.model.ptr:
            from esl_mjx.sim.mink_ik import MinkIK  # deferred: mink imports in ~0.3 s

            self._ik = MinkIK(physics.model.ptr)
        return self._ik

    def initialize_episode(self, physics: WriterPhysics) -> None:
        """Picks the reference demo and puts the pen, at rest, on its first point."""
        index = self.demo if self.demo is not None else int(self.random.randint(len(self._demos)))
        self.reference = self._demos[index]
        q, err = self._mink(physics).solve(robots.HOME_QPOS, self.board.to_board(self.reference[0]))
        if err > 1e-3:
            raise InvalidConfigError(f"start point {self.reference[0].tolist()} unreachable (IK error {err:.4f} m)")
        self._q_ik = q
        physics.set_arm(q)
        super().initialize_episode(physics)

    def action_spec(self, physics: WriterPhysics) -> specs.BoundedArray:
        if self.action_space == "pen":
            return specs.BoundedArray((2,), np.float64, self.board.lasa_low, self.board.lasa_high, name="pen_waypoint")
        lo, hi = physics.ctrl_range().T
        return specs.BoundedArray((7,), np.float64, lo, hi, name="joint_targets")

    def _checked(self, action, physics: WriterPhysics) -> np.ndarray:
        spec = self.action_spec(physics)
        a = np.asarray(getattr(action, "continuous_actions", action), dtype=np.float64)
        if a.shape != spec.shape:
            raise InvalidActionError(f"{spec.name} action must have shape {spec.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidActionError(f"{spec.name} action has non-finite entries: {a.tolist()}")
        return np.clip(a, spec.minimum, spec.maximum)  # documented: out-of-bounds is clipped

    def before_step(self, action, physics: WriterPhysics) -> None:
        """Validates/clips the action, runs IK for pen actions, adds joint noise, sets ctrl."""
        a = self._checked(action, physics)
        if self.action_space == "pen":
            ik, target = self._mink(physics), self.board.to_board(a)
            for _ in range(self.ik_iterations):
                self._q_ik = ik.step(self._q_ik, target)
            a = self._q_ik
        if self.joint_noise > 0:
            a = a + self.joint_noise * self.random.standard_normal(a.shape)
        lo, hi = physics.ctrl_range().T
        physics.set_control(np.clip(a, lo, hi))

    def pen_position(self, physics: WriterPhysics) -> np.ndarray:
        """The pen tip projected on the board, LASA units (2,)."""
        return self.board.to_lasa(physics.pen_tip())

    def get_observation(self, physics: WriterPhysics) -> collections.OrderedDict:
        k = self.step_index(physics)
        idx = np.minimum(np.arange(k + 1, k + 1 + self.lookahead), len(self.reference) - 1)
        obs = collections.OrderedDict()
        obs["joint_positions"] = physics.joint_positions()
        obs["joint_velocities"] = physics.joint_velocities()
        obs["pen_position"] = self.pen_position(physics)
        obs["pen_height"] = np.array([physics.pen_height(self.mapping.board_height)])
        obs["reference"] = self.reference[idx].copy()  # (lookahead, 2)
        obs["progress"] = np.array([min(k / self.n_steps, 1.0)])
        return obs

    def observation_spec(self, physics: WriterPhysics) -> collections.OrderedDict:
        shapes = {"joint_positions": (7,), "joint_velocities": (7,), "pen_position": (2,),
                  "pen_height": (1,), "reference": (self.lookahead, 2), "progress": (1,)}  # fmt: skip
        return collections.OrderedDict((k, specs.Array(s, np.float64, name=k)) for k, s in shapes.items())

    def path_distance(self, physics: WriterPhysics) -> float:
        """In-plane distance (LASA units) from the pen to the nearest reference point."""
        return float(np.min(np.linalg.norm(self.reference - self.pen_position(physics), axis=-1)))

    def get_reward(self, physics: WriterPhysics) -> float:
        on_path = rewards.tolerance(self.path_distance(physics), bounds=(0.0, self.path_tolerance),
                                    margin=self.path_margin)  # fmt: skip
        height = physics.pen_height(self.mapping.board_height)
        on_board = rewards.tolerance(height, bounds=(-_HEIGHT_TOLERANCE, _HEIGHT_TOLERANCE), margin=_HEIGHT_MARGIN)
        return float(on_path * on_board)

    def get_termination(self, physics: WriterPhysics):
        """Discount 1.0 (a time-out, not a failure) once the drawing time is up."""
        return 1.0 if self.step_index(physics) >= self.n_steps else None


def _factory(shape: str):
    def make(**task_kwargs) -> control.Environment:
        unknown = sorted(set(task_kwargs) - set(TASK_KWARGS))
        if unknown:
            raise InvalidConfigError(f"unknown task_kwargs {unknown}; valid: {', '.join(TASK_KWARGS)}")
        environment_kwargs = dict(task_kwargs.pop("environment_kwargs", None) or {})
        if "control_timestep" in environment_kwargs or "n_sub_steps" in environment_kwargs:
            raise InvalidConfigError(f"panda_write fixes the control timestep at {CONTROL_TIMESTEP} s")
        physics = Physics.create(visual_meshes=task_kwargs.pop("visual_meshes", True))
        task = PandaWrite(shape, **task_kwargs)
        return control.Environment(physics, task, control_timestep=CONTROL_TIMESTEP, **environment_kwargs)

    make.__name__ = make.__qualname__ = shape
    make.__doc__ = f"Returns the environment that writes LASA {shape!r} (keyword arguments: TASK_KWARGS)."
    return make


for _shape in lasa.SHAPES:
    _tags = ["multi_model" if _shape.startswith("Multi_Models") else "single_stroke"]
    _tags += ["paper"] if _shape in lasa.PAPER_SHAPES else []
    SUITE.add(*_tags)(_factory(_shape))
