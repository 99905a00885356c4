"""The CPU reference IK: mink (FrameTask + PostureTask + ConfigurationLimit, quadprog).

Same objective and costs as :mod:`esl_mjx.sim.ik` (one :class:`~esl_mjx.sim.ik.IKConfig` drives
both), solved as mink's QP with the joint limits as inequality constraints. It is the
oracle the JAX twin is tested against, and a convenient CPU solver for scripts.

>>> import robots
>>> from esl_mjx.sim.mink_ik import MinkIK
>>> ik = MinkIK(robots.load_model(visual_meshes=False))
>>> q, err = ik.solve(robots.HOME_QPOS, [0.45, 0.1, robots.BOARD_HEIGHT])
>>> bool(err < 1e-3)
True
"""

from __future__ import annotations

import mujoco
import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.ik import IKConfig

__all__ = ["MinkIK"]


class MinkIK:
    """mink IK of one site towards position targets with a fixed target orientation.

    Args:
      model: CPU model (hinge joints).
      site: name of the controlled site; defaults to the pen tip.
      posture: (nq,) posture target; defaults to the writer's home pose.
      rotation: (3, 3) target orientation of the site; defaults to pen pointing down.
      config: costs and gains, shared with the JAX twin.
      solver: a ``qpsolvers`` backend name.
    """

    def __init__(
        self, model: mujoco.MjModel, site: str | None = None, posture=None, rotation=None,
        config: IKConfig | None = None, solver: str = "quadprog",
    ):  # fmt: skip
        import mink  # deferred: only the reference needs it
        import robots

        self.model = model
        self.config = config or IKConfig()
        self.solver = solver
        self.site = site or robots.PEN_TIP_SITE
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, self.site) < 0:
            raise InvalidConfigError(f"model has no site named {self.site!r}")
        posture = robots.HOME_QPOS if posture is None else posture
        self.rotation = np.asarray(robots.PEN_DOWN if rotation is None else rotation, dtype=np.float64)
        self.configuration = mink.Configuration(model)
        c = self.config
        self.frame_task = mink.FrameTask(
            self.site, "site", position_cost=c.position_cost, orientation_cost=c.orientation_cost,
            gain=c.gain, lm_damping=c.lm_damping,
        )  # fmt: skip
        self.posture_task = mink.PostureTask(model, cost=c.posture_cost, gain=c.gain)
        self.posture_task.set_target(np.asarray(posture, dtype=np.float64))
        self.limits = [mink.ConfigurationLimit(model, gain=c.limit_gain)]
        self._mink = mink

    def set_target(self, position) -> None:
        """Sets the site's target position (3,) (orientation stays ``rotation``)."""
        so3 = self._mink.SO3.from_matrix(self.rotation)
        self.frame_task.set_target(self._mink.SE3.from_rotation_and_translation(so3, np.asarray(position, float)))

    def step(self, q, position, limits: bool = True) -> np.ndarray:
        """One mink step from ``q`` (nq,) towards ``position`` (3,): returns ``q + v dt``."""
        self.configuration.update(np.asarray(q, dtype=np.float64))
        self.set_target(position)
        v = self._mink.solve_ik(
            self.configuration, [self.frame_task, self.posture_task], dt=1.0, solver=self.solver,
            damping=self.config.damping, limits=self.limits if limits else [],
        )  # fmt: skip
        return self.configuration.integrate(v, 1.0)

    def site_position(self, q) -> np.ndarray:
        """Forward kinematics: the site position (3,) at ``q``."""
        self.configuration.update(np.asarray(q, dtype=np.float64))
        return self.configuration.get_transform_frame_to_world(self.site, "site").translation()

    def solve(self, q0, position, iterations: int = 100, tol: float = 1e-5) -> tuple[np.ndarray, float]:
        """Iterates :meth:`step` until the position error is below ``tol`` metres.

        Returns the joint positions (nq,) and the final position error (metres).
        """
        q = np.asarray(q0, dtype=np.float64)
        target = np.asarray(position, dtype=np.float64)
        for _ in range(iterations):
            if np.linalg.norm(self.site_position(q) - target) < tol:
                break
            q = self.step(q, target)
        return q, float(np.linalg.norm(self.site_position(q) - target))
