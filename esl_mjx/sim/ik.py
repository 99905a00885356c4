"""Differential inverse kinematics of the pen tip in JAX: mink's formulation, on MJX.

One step solves the same quadratic objective as ``mink.solve_ik`` with a ``FrameTask``
on the pen-tip site (position and orientation costs), a ``PostureTask`` and a
``ConfigurationLimit``, in the unconstrained (Levenberg-Marquardt / damped least squares)
form::

    e  = log(T_b^-1 T_t)              # (6,) body twist error [translation, rotation]
    J  = -jlog(T_t^-1 T_b) @ J_b      # (6, nv) with J_b the site's body-frame Jacobian
    H  = J^T C^2 J + c_p^2 I + (damping + lm * |gain C e|^2) I     # (nv, nv)
    g  = gain (J^T C^2 e + c_p^2 (q - q_posture))                   # (nv,)
    dq = clip(-H^-1 g, limit_gain (q_lo - q), limit_gain (q_hi - q))

With no joint limit active this equals mink's step exactly (its QP has the same
minimiser); where one is active we clip instead of re-solving the QP, which keeps the
step a 7x7 solve that ``jit``, ``vmap`` and ``grad`` all go through. The site's pose and
``J_b`` come from the closed-form chain kinematics of :mod:`esl_mjx.sim.chain` (the numbers of
``mjx.kinematics`` + ``mjx.jac``, to float rounding, in a small fraction of the operations).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim import chain as chain_fk

__all__ = ["IKConfig", "IKProblem", "make_problem", "site_pose", "frame_error", "ik_step", "solve"]


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Costs and gains of the IK objective (mink's names and meanings)."""

    position_cost: float = 1.0  # FrameTask position cost
    orientation_cost: float = 0.3  # FrameTask orientation cost (pen pointing down)
    posture_cost: float = 1e-3  # PostureTask cost (small: it biases the fixed point by ~cost^2)
    lm_damping: float = 1e-2  # FrameTask lm_damping: extra damping where the error is large
    damping: float = 1e-6  # solve_ik damping on the diagonal
    gain: float = 1.0  # task gain (both tasks)
    limit_gain: float = 0.95  # ConfigurationLimit gain

    def __post_init__(self):
        for name in ("position_cost", "orientation_cost", "posture_cost", "lm_damping", "damping"):
            if not getattr(self, name) >= 0.0:
                raise InvalidConfigError(f"IKConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("gain", "limit_gain"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise InvalidConfigError(f"IKConfig.{name} must be in (0, 1], got {getattr(self, name)!r}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IKProblem:
    """Model-derived constants of the IK (a pytree, so it is passed, never captured)."""

    q_lower: jax.Array  # (nv,)
    q_upper: jax.Array  # (nv,)
    posture: jax.Array  # (nv,)
    rotation: jax.Array  # (3, 3) target orientation of the pen-tip site (pen down)
    chain: chain_fk.Chain  # the site's kinematic chain


def make_problem(m: mujoco.MjModel, site: str, posture, rotation) -> IKProblem:
    """Builds the IK constants for site ``site`` of the CPU model ``m`` (hinge joints only)."""
    chain = chain_fk.make_chain(m, site)  # refuses a missing site
    if m.nq != m.nv:
        raise InvalidConfigError(f"IK supports hinge/slide joints only (nq == nv), got nq={m.nq} nv={m.nv}")
    lo, hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
    lo[~m.jnt_limited.astype(bool)], hi[~m.jnt_limited.astype(bool)] = -np.inf, np.inf
    return IKProblem(
        q_lower=jnp.asarray(lo), q_upper=jnp.asarray(hi), posture=jnp.asarray(posture),
        rotation=jnp.asarray(rotation), chain=chain,
    )  # fmt: skip


def _vee(a: jax.Array) -> jax.Array:
    return 0.5 * jnp.stack([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def _hat(w: jax.Array) -> jax.Array:
    z = jnp.zeros_like(w[0])
    return jnp.stack([jnp.stack([z, -w[2], w[1]]), jnp.stack([w[2], z, -w[0]]), jnp.stack([-w[1], w[0], z])])


def _so3_log(r: jax.Array) -> jax.Array:
    """Rotation vector of ``r`` (3, 3), smooth (and safely differentiable) near identity."""
    w = _vee(r)  # sin(theta) * axis
    c = 0.5 * (jnp.trace(r) - 1.0)  # cos(theta)
    s2 = w @ w
    small = s2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    k = jnp.where(small, 1.0 + s2 / 6.0, jnp.arctan2(s, c) / s)  # theta / sin(theta)
    return k * w


def _se3_log(r: jax.Array, p: jax.Array) -> jax.Array:
    """Twist [rho, omega] (6,) of the transform (r (3,3), p (3,))."""
    omega = _so3_log(r)
    t2 = omega @ omega
    small = t2 < 1e-8
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    t2s = jnp.where(small, 1.0, t2)
    beta = jnp.where(small, 1.0 / 12.0 + t2 / 720.0, (1.0 - 0.5 * t * jnp.cos(0.5 * t) / jnp.sin(0.5 * t)) / t2s)
    w = _hat(omega)
    v_inv = jnp.eye(3, dtype=r.dtype) - 0.5 * w + beta * (w @ w)
    return jnp.concatenate([v_inv @ p, omega])


def _se3_jlog(r: jax.Array, p: jax.Array) -> jax.Array:
    """Right-Jacobian inverse (6, 6) of the log at (r, p): d log(T exp(d)) / d d at d = 0."""

    def perturbed(d):  # first-order T exp(d); exact derivative along the group's tangent
        return _se3_log(r @ (jnp.eye(3, dtype=r.dtype) + _hat(d[3:])), p + r @ d[:3])

    return jax.jacfwd(perturbed)(jnp.zeros(6, dtype=r.dtype))


def site_pose(problem: IKProblem, q: jax.Array):
    """Forward kinematics at ``q``: (position (3,), rotation (3,3), body Jacobian (6, nv))."""
    pos, rot, jacp, jacr = chain_fk.site_pose(problem.chain, q)  # world-aligned (3, nv) each
    jac_b = jnp.concatenate([rot.T @ jacp, rot.T @ jacr])  # (6, nv) local frame
    return pos, rot, jac_b


def frame_error(pos, rot, target_pos, target_rot):
    """mink FrameTask error and Jacobian factor: e (6,), -jlog(T_tb) (6, 6)."""
    e = _se3_log(rot.T @ target_rot, rot.T @ (target_pos - pos))  # log(T_bt)
    jl = _se3_jlog(target_rot.T @ rot, target_rot.T @ (pos - target_pos))  # jlog(T_tb)
    return e, -jl


def ik_step(
    q: jax.Array, target: jax.Array, problem: IKProblem, config: IKConfig
) -> tuple[jax.Array, jax.Array]:
    """One damped-least-squares step from ``q`` (nv,) towards pen-tip ``target`` (3,).

    Returns the new joint positions (nv,) and the pen-tip position error norm at ``q`` (scalar, metres).
    """
    pos, rot, jac_b = site_pose(problem, q)
    e, jfac = frame_error(pos, rot, target, problem.rotation)
    jac = jfac @ jac_b  # (6, nv)
    cost = jnp.array([config.position_cost] * 3 + [config.orientation_cost] * 3, dtype=q.dtype)
    we = cost * (-config.gain * e)  # mink's weighted error
    wj = cost[:, None] * jac  # (6, nv)
    ep = -config.gain * (q - problem.posture)  # posture error, J = I
    nv = q.shape[0]
    mu = config.damping + config.lm_damping * (we @ we)
    hess = wj.T @ wj + (config.posture_cost**2 + mu) * jnp.eye(nv, dtype=q.dtype)  # (nv, nv)
    grad = -(wj.T @ we) - config.posture_cost**2 * ep  # (nv,)
    dq = -jnp.linalg.solve(hess, grad)
    lo = config.limit_gain * (problem.q_lower - q)
    hi = config.limit_gain * (problem.q_upper - q)
    dq = jnp.clip(dq, jnp.minimum(lo, 0.0), jnp.maximum(hi, 0.0))
    return q + dq, jnp.linalg.norm(target - pos)


def solve(
    q0: jax.Array, target: jax.Array, problem: IKProblem, config: IKConfig, iterations: int,
    unroll: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """``iterations`` IK steps from ``q0`` (``lax.scan``: reverse-differentiable; ``unroll``: no loop).

    Returns the final joint positions (nv,) and the pen-tip error norm there (scalar).
    """

    def body(q, _):
        q, _err = ik_step(q, target, problem, config)
        return q, None

    q, _ = jax.lax.scan(body, q0, None, length=iterations, unroll=unroll)
    pos, _, _ = site_pose(problem, q)
    return q, jnp.linalg.norm(target - pos)
