"""Joint paths for rendering tests: mink IK solved point by point along board targets, from home."""

import numpy as np

import robots
from esl_mjx.sim.mink_ik import MinkIK
from tasks.physics import compiled_model

__all__ = ["ik_joint_path"]


def ik_joint_path(board: np.ndarray) -> np.ndarray:
    """Joint positions (n, 7) reaching the board points (n, 3) in turn, each to 1e-4 (asserted)."""
    ik = MinkIK(compiled_model(visual_meshes=False))
    q, out = robots.HOME_QPOS, []
    for target in board:
        q, err = ik.solve(q, target)
        assert err < 1e-4, err
        out.append(q)
    return np.array(out)
