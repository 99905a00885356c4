"""Seeded Gaussian joint noise: on measured joint positions and on actuator targets.

Both scales are in radians and are applied at every control step of the writer, from
the PRNG key the environment state carries (so a rollout is reproducible from its seed).
The scales live in a pytree, so changing them does not recompile a jitted rollout.

>>> import jax, jax.numpy as jnp
>>> n = JointNoise.create(qpos=0.0, ctrl=0.0)
>>> q, u = perturb(n, jax.random.key(0), jnp.zeros(7), jnp.ones(7))
>>> float(q.sum()), float(u.sum())
(0.0, 7.0)
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from esl_mjx.errors import InvalidConfigError

__all__ = ["JointNoise", "perturb"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class JointNoise:
    """Standard deviations (rad) of the joint-position and actuator-target noise."""

    qpos_sigma: jax.Array  # () rad, added to the joint positions of the simulated arm
    ctrl_sigma: jax.Array  # () rad, added to the position targets sent to the actuators

    @classmethod
    def create(cls, qpos: float = 0.0, ctrl: float = 0.0) -> JointNoise:
        """Validated constructor (host side): both scales finite and >= 0."""
        for name, v in (("qpos", qpos), ("ctrl", ctrl)):
            if not (math.isfinite(float(v)) and float(v) >= 0.0):
                raise InvalidConfigError(f"joint noise sigma {name!r} must be finite and >= 0, got {v!r}")
        return cls(qpos_sigma=jnp.asarray(qpos, jnp.float32), ctrl_sigma=jnp.asarray(ctrl, jnp.float32))


def perturb(noise: JointNoise, rng: jax.Array, qpos: jax.Array, ctrl: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Returns ``qpos + qpos_sigma * N(0, I)`` and ``ctrl + ctrl_sigma * N(0, I)`` (nq,), (nu,)."""
    kq, ku = jax.random.split(rng)
    eq = jax.random.normal(kq, qpos.shape, qpos.dtype)
    eu = jax.random.normal(ku, ctrl.shape, ctrl.dtype)
    return qpos + noise.qpos_sigma.astype(qpos.dtype) * eq, ctrl + noise.ctrl_sigma.astype(ctrl.dtype) * eu
