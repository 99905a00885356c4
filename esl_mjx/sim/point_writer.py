"""A trivial fast stand-in for the MJX writer (brax keeps one to keep training tests quick).

Used by the sim tests and by ``bench/reliability.py`` (whose killed ``sim`` workers must train
in seconds), so it lives in the library rather than under ``tests/``.

Same pure interface as :class:`esl_mjx.sim.writer.Writer`: ``reset(params, rng, start)`` and
``step(params, state, waypoint)`` with ``state.pen``, ``state.data.qpos`` and the sticky
``state.metrics`` flags. The pen is a first-order lag towards each waypoint plus seeded
Gaussian noise; an arm whose start has ``x > diverge_above`` blows up to inf/NaN within
a few steps (the injected diverging arm of the NaN-safety tests).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

__all__ = ["PointParams", "PointData", "PointState", "PointWriter"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PointParams:
    sigma: jax.Array  # () noise std (LASA units) per control step
    gain: jax.Array  # () fraction of the way to the waypoint per step


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PointData:
    qpos: jax.Array  # (2,) = pen (the "joint" state)
    start: jax.Array  # (2,)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PointState:
    data: PointData
    pen: jax.Array  # (2,)
    rng: jax.Array
    metrics: dict


class PointWriter:
    """The pen as a point: ``pen <- pen + gain (waypoint - pen) + sigma N(0, I)``, no arm."""

    def __init__(self, diverge_above: float = 1e3):
        self.diverge_above = diverge_above

    def params(self, qpos_noise: float = 0.0, ctrl_noise: float = 0.0, gain: float = 0.6) -> PointParams:
        return PointParams(jnp.asarray(qpos_noise, jnp.float32), jnp.asarray(gain, jnp.float32))

    def reset(self, params: PointParams, rng: jax.Array, start: jax.Array) -> PointState:
        f = jnp.asarray(False)
        return PointState(PointData(start, start), start, rng,
                          dict(unreachable=jnp.asarray(start[1] > self.diverge_above), invalid_waypoint=f))

    def step(self, params: PointParams, state: PointState, waypoint: jax.Array) -> PointState:
        rng, key = jax.random.split(state.rng)
        pen = state.pen + params.gain * (waypoint - state.pen) + params.sigma * jax.random.normal(key, (2,))
        pen = pen * jnp.where(state.data.start[0] > self.diverge_above, 1e30, 1.0)  # overflows: inf, then NaN
        pen = pen - jnp.where(state.data.start[0] > self.diverge_above, pen[::-1], 0.0)
        m = dict(unreachable=state.metrics["unreachable"],
                 invalid_waypoint=state.metrics["invalid_waypoint"] | ~jnp.all(jnp.isfinite(waypoint)))
        return PointState(PointData(pen, state.data.start), pen, rng, m)
