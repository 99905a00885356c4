"""Forward kinematics of a serial chain of hinge joints: a site's pose and Jacobian in closed form.

MuJoCo places each body ``b`` on the path from the world to the site's body (parent first) at
its offset ``(p0_b, R0_b)`` in the parent frame, then turns its hinge (axis ``a_b`` and anchor
``c_b`` in the body frame) by ``theta_b = q_b - qpos0_b``::

    R_b = R_parent R0_b rot(a_b, theta_b)             rot(a, t) = I + sin t [a]x + (1 - cos t) [a]x^2
    p_b = p_parent + R_parent p0_b + (R_parent R0_b - R_b) c_b     (the anchor stays where it was)
    site:  p = p_b + R_b s_p,   R = R_b s_R

and the world-aligned Jacobian column of hinge ``j`` (its world axis ``w_j = R_j a_j``, anchor
``x_j = p_j + R_j c_j``) is ``jacp_j = w_j x (p - x_j)``, ``jacr_j = w_j``.

This is what ``mjx.kinematics`` + ``mjx.jac`` compute for the site, in a small fraction of
the operations MJX's generic tree code traces, so the IK of every control step (and its
reverse pass) is a few small fused kernels. Only chains of hinge joints (at most one per body) are accepted: the Panda writer.

>>> import mujoco
>>> m = mujoco.MjModel.from_xml_string('''<mujoco><worldbody><body pos="0 0 1">
...   <joint type="hinge" axis="0 0 1"/><geom size="0.1" mass="1"/>
...   <site name="tip" pos="1 0 0"/></body></worldbody></mujoco>''')
>>> c = make_chain(m, "tip")
>>> pos, rot, jacp, jacr = site_pose(c, jnp.array([jnp.pi / 2]))
>>> [round(float(v), 6) + 0.0 for v in pos], [round(float(v), 6) + 0.0 for v in jacp[:, 0]]
([0.0, 1.0, 1.0], [-1.0, 0.0, 0.0])
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from esl_mjx.errors import InvalidConfigError

__all__ = ["Chain", "make_chain", "site_pose", "place_body", "axis_rotation"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Chain:
    """The constants of one site's chain (a pytree: pass it, never capture it). K bodies, parent first."""

    body_pos: jax.Array  # (K, 3) p0: offset in the parent frame
    body_rot: jax.Array  # (K, 3, 3) R0
    axis: jax.Array  # (K, 3) hinge axis in the body frame (zeros where the body has no joint)
    anchor: jax.Array  # (K, 3) hinge anchor in the body frame
    qpos0: jax.Array  # (K,) the hinge's reference angle
    site_pos: jax.Array  # (3,) site offset in its body's frame
    site_rot: jax.Array  # (3, 3)
    dof: tuple = dataclasses.field(metadata=dict(static=True), default=())  # (K,) qpos/dof address, -1: no joint
    nv: int = dataclasses.field(metadata=dict(static=True), default=0)


def make_chain(m: mujoco.MjModel, site: str) -> Chain:
    """The chain from the world to site ``site`` of the CPU model ``m`` (hinge joints only)."""
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        raise InvalidConfigError(f"model has no site named {site!r}")
    path, b = [], int(m.site_bodyid[sid])
    while b > 0:
        path.append(b)
        b = int(m.body_parentid[b])
    path.reverse()
    pos, rot, axis, anchor, qpos0, dof = [], [], [], [], [], []
    for b in path:
        n = int(m.body_jntnum[b])
        if n > 1:
            raise InvalidConfigError(f"body {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)!r} has {n} joints; "
                                     "the chain supports at most one hinge per body")
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, m.body_quat[b])
        pos.append(m.body_pos[b]), rot.append(r.reshape(3, 3))
        if n == 0:
            axis.append(np.zeros(3)), anchor.append(np.zeros(3)), qpos0.append(0.0), dof.append(-1)
            continue
        j = int(m.body_jntadr[b])
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InvalidConfigError(f"joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)!r} is not a hinge "
                                     f"(type {int(m.jnt_type[j])}); the chain supports hinges only")
        axis.append(m.jnt_axis[j]), anchor.append(m.jnt_pos[j])
        qpos0.append(m.qpos0[m.jnt_qposadr[j]]), dof.append(int(m.jnt_dofadr[j]))
    sr = np.zeros(9)
    mujoco.mju_quat2Mat(sr, m.site_quat[sid])
    # float64 NumPy leaves, as mjx.put_model keeps the model's: a jitted call takes them at its precision
    return Chain(body_pos=np.array(pos), body_rot=np.array(rot), axis=np.array(axis), anchor=np.array(anchor),
                 qpos0=np.array(qpos0), site_pos=m.site_pos[sid].copy(), site_rot=sr.reshape(3, 3), dof=tuple(dof),
                 nv=int(m.nv))


def axis_rotation(a: jax.Array, t: jax.Array) -> jax.Array:
    """Rodrigues: the rotation by angle ``t`` about the unit axis ``a`` (3,)."""
    z = jnp.zeros_like(t)
    k = jnp.stack([jnp.stack([z, -a[2], a[1]]), jnp.stack([a[2], z, -a[0]]), jnp.stack([-a[1], a[0], z])])
    return jnp.eye(3, dtype=k.dtype) + jnp.sin(t) * k + (1.0 - jnp.cos(t)) * (k @ k)


def place_body(pos: jax.Array, rot: jax.Array, pos0: jax.Array, rot0: jax.Array, axis=None, anchor=None,
               angle=None):
    """A body's world frame from its parent's ``(pos, rot)``, its offset ``(pos0, rot0)`` and, with a hinge,
    the turn by ``angle`` about ``axis`` through ``anchor`` (body frame): ``(pos, rot, world anchor, world
    axis)``, the last two None without a hinge (module docstring)."""
    pos, rot = pos + rot @ pos0, rot @ rot0
    if axis is None:
        return pos, rot, None, None
    x, w = pos + rot @ anchor, rot @ axis
    rot = rot @ axis_rotation(axis, angle)
    return x - rot @ anchor, rot, x, w


def site_pose(chain: Chain, q: jax.Array):
    """The site's world position (3,), rotation (3, 3) and world-aligned Jacobians ``jacp``, ``jacr``
    (3, nv) at joint positions ``q`` (nv,) (module docstring)."""
    dtype = q.dtype
    r, p = jnp.eye(3, dtype=dtype), jnp.zeros(3, dtype)
    hinges = []

    def leaf(x, k):
        return x[k].astype(dtype)

    for k, d in enumerate(chain.dof):
        hinge = () if d < 0 else (leaf(chain.axis, k), leaf(chain.anchor, k), q[d] - leaf(chain.qpos0, k))
        p, r, x, w = place_body(p, r, leaf(chain.body_pos, k), leaf(chain.body_rot, k), *hinge)
        if d >= 0:
            hinges.append((d, x, w))
    pos = p + r @ chain.site_pos.astype(dtype)
    rot = r @ chain.site_rot.astype(dtype)
    cols = {d: (jnp.cross(w, pos - x), w) for d, x, w in hinges}
    zero = jnp.zeros(3, dtype)
    jacp = jnp.stack([cols[d][0] if d in cols else zero for d in range(chain.nv)], axis=1)
    jacr = jnp.stack([cols[d][1] if d in cols else zero for d in range(chain.nv)], axis=1)
    return pos, rot, jacp, jacr
