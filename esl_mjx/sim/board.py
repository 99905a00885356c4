"""LASA dataset units <-> board coordinates in metres (the robot's base frame).

The mapping is a similarity (uniform scale, a quarter turn, a shift), so it keeps the
aspect ratio and the handedness of a drawing as seen from behind the robot: LASA's
"up" (+y) is away from the robot (+x on the board), LASA's "right" (+x) is the robot's
right (-y on the board). A LASA box (default [-50, 50]^2, which holds every LASA shape)
is fitted, centred, into the board region (default the authors' x in [0.3, 0.6] m,
y in [-0.3, 0.3] m), so the default scale is 3 mm per LASA unit.

>>> import numpy as np
>>> bm = BoardMapping()
>>> np.asarray(bm.to_board(np.array([0.0, 0.0])), float).round(3).tolist()
[0.45, 0.0, 0.25]
>>> float(bm.scale)
0.003
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from esl_mjx.errors import InvalidConfigError, InvalidCurveError, UnreachableTargetError
from robots.panda_writer import BOARD_HEIGHT

__all__ = ["BoardMapping"]


def _pair(name: str, v) -> tuple[float, float]:
    lo, hi = (float(x) for x in v)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InvalidConfigError(f"BoardMapping.{name} must be a finite (lo, hi) with lo < hi, got {v!r}")
    return lo, hi


@dataclasses.dataclass(frozen=True)
class BoardMapping:
    """Aspect-preserving map between LASA units and board metres.

    Attributes:
      x_range: board region along the robot's forward axis x (m).
      y_range: board region along the robot's lateral axis y (m).
      lasa_x_range, lasa_y_range: the LASA box fitted into the region (dataset units).
      origin: board (x, y) of the LASA box centre; ``None`` is the region's centre.
      board_height: z of the board surface (m).
      pen_height: pen-tip height above the surface when writing (m; 0 touches).
    """

    x_range: tuple[float, float] = (0.3, 0.6)
    y_range: tuple[float, float] = (-0.3, 0.3)
    lasa_x_range: tuple[float, float] = (-50.0, 50.0)
    lasa_y_range: tuple[float, float] = (-50.0, 50.0)
    origin: tuple[float, float] | None = None
    board_height: float = BOARD_HEIGHT
    pen_height: float = 0.0

    def __post_init__(self):
        for name in ("x_range", "y_range", "lasa_x_range", "lasa_y_range"):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        if self.origin is not None:
            ox, oy = (float(v) for v in self.origin)
            if not (math.isfinite(ox) and math.isfinite(oy)):
                raise InvalidConfigError(f"BoardMapping.origin must be finite, got {self.origin!r}")
            object.__setattr__(self, "origin", (ox, oy))
        for name in ("board_height", "pen_height"):
            if not math.isfinite(float(getattr(self, name))):
                raise InvalidConfigError(f"BoardMapping.{name} must be finite, got {getattr(self, name)!r}")

    @classmethod
    def fit(cls, curves, margin: float = 0.05, **kwargs) -> BoardMapping:
        """The mapping whose LASA box is the bounding box of ``curves`` (..., 2), padded by
        ``margin`` (a fraction of the larger side), as the authors mapped each shape."""
        pts = np.asarray(curves, dtype=np.float64).reshape(-1, 2)
        if pts.size == 0 or not np.all(np.isfinite(pts)):
            raise InvalidConfigError("BoardMapping.fit needs a non-empty, finite (..., 2) array")
        lo, hi = pts.min(0), pts.max(0)
        pad = margin * float(max(hi - lo)) + 1e-9
        return cls(lasa_x_range=(lo[0] - pad, hi[0] + pad), lasa_y_range=(lo[1] - pad, hi[1] + pad), **kwargs)

    @property
    def scale(self) -> float:
        """Metres per LASA unit."""
        sx = (self.x_range[1] - self.x_range[0]) / (self.lasa_y_range[1] - self.lasa_y_range[0])
        sy = (self.y_range[1] - self.y_range[0]) / (self.lasa_x_range[1] - self.lasa_x_range[0])
        return min(sx, sy)

    @property
    def center(self) -> tuple[float, float]:
        """Board (x, y) of the LASA box centre."""
        if self.origin is not None:
            return self.origin
        return (sum(self.x_range) / 2, sum(self.y_range) / 2)

    @property
    def z(self) -> float:
        """Pen-tip target height (m)."""
        return self.board_height + self.pen_height

    def _lasa_center(self) -> tuple[float, float]:
        return (sum(self.lasa_x_range) / 2, sum(self.lasa_y_range) / 2)

    def to_board(self, p):
        """LASA points (..., 2) -> pen-tip targets (..., 3) in metres (jnp arrays)."""
        p = jnp.asarray(p)
        (mx, my), (cx, cy), s = self._lasa_center(), self.center, self.scale
        bx = cx + s * (p[..., 1] - my)
        by = cy - s * (p[..., 0] - mx)
        return jnp.stack([bx, by, jnp.full_like(bx, self.z)], axis=-1)

    def to_lasa(self, b):
        """Board points (..., 2) or (..., 3) in metres -> LASA units (..., 2); z is ignored."""
        b = jnp.asarray(b)
        (mx, my), (cx, cy), s = self._lasa_center(), self.center, self.scale
        lx = mx - (b[..., 1] - cy) / s
        ly = my + (b[..., 0] - cx) / s
        return jnp.stack([lx, ly], axis=-1)

    def contains(self, p, tol: float = 1e-9):
        """Whether LASA points (..., 2) land inside the board region (bool (...,))."""
        b = self.to_board(p)
        return (
            (b[..., 0] >= self.x_range[0] - tol) & (b[..., 0] <= self.x_range[1] + tol)
            & (b[..., 1] >= self.y_range[0] - tol) & (b[..., 1] <= self.y_range[1] + tol)
        )  # fmt: skip

    def check(self, p) -> None:
        """Host-side check: ``InvalidCurveError`` if non-finite, ``UnreachableTargetError`` if off the region."""
        a = np.asarray(p, dtype=np.float64)
        if a.ndim == 0 or a.shape[-1] != 2:
            raise InvalidCurveError(f"waypoints must have shape (..., 2), got {a.shape}")
        bad = ~np.isfinite(a).all(-1)
        if bad.any():
            i = np.argwhere(bad)[0]
            raise InvalidCurveError(f"non-finite waypoint at index {tuple(i.tolist())}: {a[tuple(i)]}")
        out = ~np.asarray(self.contains(a))
        if out.any():
            i = tuple(np.argwhere(out)[0].tolist())
            raise UnreachableTargetError(
                f"waypoint {a[i].tolist()} at index {i} maps to board point "
                f"{np.asarray(self.to_board(a[i]))[:2].round(4).tolist()} m, outside the region "
                f"x in {self.x_range}, y in {self.y_range}"
            )
