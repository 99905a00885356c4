"""References for the protocol tests: policies whose drawing is known in closed form, and a LASA
loader whose held-out demo is garbage after its start point."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from esl_mjx.models.policy import Policy

__all__ = ["glide", "tamper_demo"]


def glide(goal, speed: float) -> Policy:
    """Moves ``speed`` units per point straight to ``goal`` (broadcast to any batch) and stops there;
    4 points per query, no state."""
    goal = jnp.asarray(goal, jnp.float32)

    def step(params, carry, pos):
        pts, p = [], pos
        for _ in range(4):
            d = goal - p
            n = jnp.linalg.norm(d, axis=-1, keepdims=True)
            p = jnp.where(n > speed, p + speed * d / jnp.maximum(n, 1e-9), goal)
            pts.append(p)
        return carry, jnp.stack(pts, axis=-2)

    return Policy("glide", lambda params, batch: jnp.zeros(batch), step, 4)


def tamper_demo(monkeypatch, k: int) -> None:
    """``esl_mjx.data.lasa.load`` returns demo ``k`` of every shape replaced by noise after its start
    point: a run that never trains on demo k draws it the same, bit for bit."""
    from esl_mjx.data import lasa

    real = lasa.load

    def tampered(name):
        d = real(name)
        pos = d.pos.copy()
        pos[k, 1:] = np.random.default_rng(0).normal(scale=40.0, size=pos[k, 1:].shape)
        return d._replace(pos=pos)

    monkeypatch.setattr(lasa, "load", tampered)
