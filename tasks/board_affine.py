"""A float64 NumPy twin of :class:`esl_mjx.sim.board.BoardMapping` for host-side control loops.

``BoardMapping`` is a similarity written in ``jax.numpy`` (for jitted MJX code); a CPU
control loop calling it once per step would pay JAX dispatch every 10 ms and import JAX
at all. The map is affine, so three evaluations of the mapping determine it exactly:
``board = A @ lasa + b``; the inverse uses the board-plane part of ``A``.

>>> from esl_mjx.sim.board import BoardMapping
>>> aff = BoardAffine.from_mapping(BoardMapping())
>>> aff.to_board([0.0, 0.0]).round(3).tolist()
[0.45, 0.0, 0.25]
>>> aff.to_lasa(aff.to_board([10.0, -20.0])).round(6).tolist()
[10.0, -20.0]
"""

from __future__ import annotations

import dataclasses

import numpy as np

from esl_mjx.sim.board import BoardMapping

__all__ = ["BoardAffine"]


@dataclasses.dataclass(frozen=True)
class BoardAffine:
    """``board (..., 3) = lasa (..., 2) @ A.T + b``, and back, in float64 NumPy."""

    A: np.ndarray  # (3, 2) metres per LASA unit (a scaled quarter turn, zero z row)
    b: np.ndarray  # (3,) board point of LASA (0, 0)
    lasa_low: np.ndarray  # (2,) lower corner of the mapping's LASA box
    lasa_high: np.ndarray  # (2,) upper corner of the mapping's LASA box

    @classmethod
    def from_mapping(cls, mapping: BoardMapping) -> BoardAffine:
        """Fits the affine map exactly from three evaluations of ``mapping.to_board``."""
        pts = np.asarray(mapping.to_board(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])), dtype=np.float64)
        b = pts[0]
        A = np.stack([pts[1] - b, pts[2] - b], axis=1)  # (3, 2)
        low = np.array([mapping.lasa_x_range[0], mapping.lasa_y_range[0]])
        high = np.array([mapping.lasa_x_range[1], mapping.lasa_y_range[1]])
        return cls(A=A, b=b, lasa_low=low, lasa_high=high)

    def to_board(self, p) -> np.ndarray:
        """LASA points (..., 2) -> board points (..., 3) in metres."""
        return np.asarray(p, dtype=np.float64) @ self.A.T + self.b

    def to_lasa(self, x) -> np.ndarray:
        """Board or world points (..., 2) or (..., 3) in metres -> LASA units (..., 2); z ignored."""
        xy = np.asarray(x, dtype=np.float64)[..., :2] - self.b[:2]
        return xy @ np.linalg.inv(self.A[:2]).T
