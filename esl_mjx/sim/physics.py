"""The writer's physics step: ``mjx.step``, its tree recursions written body by body.

MJX walks the body tree with a generic scan (``scan.body_tree``) whose gathers and regroupings are
most of what ``mjx.step`` traces for the Panda writer, and the end-to-end gradient traces, transforms
and compiles it for every substep. Here the same recursions are straight-line code, one body at a time
(MuJoCo numbers a parent before its children), and :func:`step` is ``mjx.step`` (MJX 3.17's stages in
``mjx.forward``'s order, and its integrator) with them (the compiled sizes: docs/benchmarks.md, "The
writer in straight-line kinematics"). For body ``b`` with parent ``p`` and at most one hinge
``j`` (axis ``a``, anchor ``c`` in the body frame, angle ``t = q_j - qpos0_j``)::

    x_b = x_p + R_p pos0_b                    R_b = R_p R0_b             (the body's rest frame)
    anchor = x_b + R_b c                      axis = R_b a
    R_b <- R_b rot(a, t)                      x_b <- anchor - R_b c      (rot: Rodrigues)
    cvel_b = cvel_p + cdof_j qdot_j           cdof_dot_j = cvel_p x cdof_j
    cacc_b = cacc_p + cdof_dot_j qdot_j       (the world's: -gravity)
    cfrc_b = I_b cacc_b + cvel_b x* (I_b cvel_b) + sum of the children's cfrc

then the inertial, geom and site frames ``(x_b + R_b local_pos, R_b local_rot)`` and
``qfrc_bias_j = cdof_j . cfrc_body(j)``. Bodies with another joint type, or mocap bodies, are refused
(:class:`~esl_mjx.errors.InvalidConfigError`): the writer's arm has neither. Equal to MJX's stages and
``mjx.step`` to float rounding, and the kinematics to CPU MuJoCo's (tests/test_physics.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import collision_driver, constraint, math, passive, sensor, smooth, solver, support
from mujoco.mjx._src import forward as mjx_forward
from mujoco.mjx._src.types import DisableBit

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.chain import place_body

__all__ = ["SCOPES", "check_model", "kinematics", "com_vel", "rne", "fwd_velocity", "forward", "step"]


def check_model(m) -> None:
    """Refuses a model this module's kinematics does not cover (a CPU ``MjModel`` or an ``mjx.Model``)."""
    if m.nmocap:
        raise InvalidConfigError(f"the writer's physics step has no mocap bodies, the model has {m.nmocap}")
    for b in range(1, m.nbody):
        n = int(m.body_jntnum[b])
        types = [int(m.jnt_type[m.body_jntadr[b] + i]) for i in range(n)]
        if n > 1 or any(t != mujoco.mjtJoint.mjJNT_HINGE for t in types):
            raise InvalidConfigError(f"body {b} has joints of types {types}; the writer's physics step supports "
                                     "at most one hinge per body")
    integrator = int(m.opt.integrator)
    if integrator not in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        raise InvalidConfigError(f"the writer's physics step integrates with Euler or implicitfast, "
                                 f"the model asks for integrator {integrator}")


def _quat(r: jax.Array) -> jax.Array:
    """Unit quaternions (n, 4) [w, x, y, z] of rotation matrices r (n, 3, 3) (Shepperd: the largest of
    4w^2, 4x^2, 4y^2, 4z^2 is the pivot, so no division is by a small number)."""
    t = jnp.stack([1 + r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2], 1 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2],
                   1 - r[:, 0, 0] + r[:, 1, 1] - r[:, 2, 2], 1 - r[:, 0, 0] - r[:, 1, 1] + r[:, 2, 2]], axis=1)
    k = jnp.argmax(t, axis=1)
    s = 0.5 / jnp.sqrt(jnp.max(t, axis=1))  # 1 / (4 |pivot component|)
    a, b, c = r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]
    d, e, f = r[:, 1, 0] + r[:, 0, 1], r[:, 0, 2] + r[:, 2, 0], r[:, 2, 1] + r[:, 1, 2]
    cands = jnp.stack([jnp.stack([t[:, 0], a, b, c], 1), jnp.stack([a, t[:, 1], d, e], 1),
                       jnp.stack([b, d, t[:, 2], f], 1), jnp.stack([c, e, f, t[:, 3]], 1)], 1)  # (n, 4, 4)
    q = jnp.take_along_axis(cands, k[:, None, None], axis=1)[:, 0] * s[:, None]
    return q * jnp.where(q[:, :1] < 0, -1.0, 1.0)  # w >= 0


def _frames(xpos, xmat, bodies, local_pos, local_quat):
    """World position and rotation of frames fixed in ``bodies`` at ``local_pos``, ``local_quat``."""
    lm = jax.vmap(math.quat_to_mat)(local_quat)
    return xpos[bodies] + jnp.einsum("nij,nj->ni", xmat[bodies], local_pos), xmat[bodies] @ lm


def kinematics(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.kinematics(m, d)`` for a tree of hinge joints (module docstring), in rotation matrices
    (``xquat`` from them, its sign chosen with w >= 0: the same rotation as MJX's)."""
    rest = jax.vmap(math.quat_to_mat)(m.body_quat)  # (nbody, 3, 3)
    xpos, xmat, anchors, axes = [m.body_pos[0]], [rest[0]], {}, {}
    for b in range(1, m.nbody):
        p, j = int(m.body_parentid[b]), int(m.body_jntadr[b])
        qa = int(m.jnt_qposadr[j]) if m.body_jntnum[b] else None
        hinge = () if qa is None else (m.jnt_axis[j], m.jnt_pos[j], d.qpos[qa] - m.qpos0[qa])
        pos, r, x, w = place_body(xpos[p], xmat[p], m.body_pos[b], rest[b], *hinge)
        if qa is not None:
            anchors[j], axes[j] = x, w
        xpos.append(pos), xmat.append(r)
    xpos, xmat = jnp.stack(xpos), jnp.stack(xmat)
    bodies = np.arange(m.nbody)
    xipos, ximat = _frames(xpos, xmat, bodies, m.body_ipos, m.body_iquat)
    d = d.replace(xanchor=jnp.stack([anchors[j] for j in range(m.njnt)]), xaxis=jnp.stack([axes[j] for j in range(m.njnt)]),
                  xpos=xpos, xquat=_quat(xmat), xmat=xmat, xipos=xipos, ximat=ximat)
    if m.ngeom:
        gx, gm = _frames(xpos, xmat, m.geom_bodyid, m.geom_pos, m.geom_quat)
        d = d.replace(geom_xpos=gx, geom_xmat=gm)
    if m.nsite:
        sx, sm = _frames(xpos, xmat, m.site_bodyid, m.site_pos, m.site_quat)
        d = d.replace(site_xpos=sx, site_xmat=sm)
    return d


def com_vel(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``smooth.com_vel``: each body's spatial velocity ``cvel_b = cvel_p + cdof_j qdot_j`` (world at rest)
    and ``cdof_dot_j = cvel_p x cdof_j`` (motion cross product), down the tree."""
    cvel, cdof_dot = [jnp.zeros(6, d.qvel.dtype)], {}
    for b in range(1, m.nbody):
        v = cvel[int(m.body_parentid[b])]
        if m.body_jntnum[b]:
            j = int(m.body_dofadr[b])
            cdof_dot[j] = math.motion_cross(v, d.cdof[j])
            v = v + d.cdof[j] * d.qvel[j]
        cvel.append(v)
    return d.tree_replace({"cvel": jnp.stack(cvel), "cdof_dot": jnp.stack([cdof_dot[j] for j in range(m.nv)])})


def rne(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``smooth.rne(flg_acc=False)``: bias forces by recursive Newton-Euler. Down the tree the bias
    acceleration ``cacc_b = cacc_p + cdof_dot_j qdot_j`` (the world's is ``-gravity``); each body's force
    ``I_b cacc_b + cvel_b x* (I_b cvel_b)``; up the tree every body adds its children's; then
    ``qfrc_bias_j = cdof_j . cfrc_{body(j)}``."""
    g = jnp.zeros(3, d.qvel.dtype) if m.opt.disableflags & DisableBit.GRAVITY else -m.opt.gravity
    cacc = [jnp.concatenate([jnp.zeros(3, d.qvel.dtype), g])]
    for b in range(1, m.nbody):
        a = cacc[int(m.body_parentid[b])]
        if m.body_jntnum[b]:
            j = int(m.body_dofadr[b])
            a = a + d.cdof_dot[j] * d.qvel[j]
        cacc.append(a)

    def force(cinert, cacc, cvel):
        return math.inert_mul(cinert, cacc) + math.motion_cross_force(cvel, math.inert_mul(cinert, cvel))

    loc = jax.vmap(force)(d._impl.cinert, jnp.stack(cacc), d.cvel)
    cfrc = [loc[b] for b in range(m.nbody)]
    for b in range(m.nbody - 1, 0, -1):  # children before parents: MuJoCo numbers a parent first
        p = int(m.body_parentid[b])
        cfrc[p] = cfrc[p] + cfrc[b]
    cfrc = jnp.stack(cfrc)
    return d.replace(qfrc_bias=jax.vmap(jnp.dot)(d.cdof, cfrc[np.asarray(m.dof_bodyid)]))


def fwd_velocity(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.forward.fwd_velocity`` with :func:`com_vel` and :func:`rne`."""
    d = d.tree_replace({"_impl.actuator_velocity": d._impl.actuator_moment @ d.qvel,
                        "_impl.ten_velocity": d._impl.ten_J @ d.qvel})
    return smooth.tendon_bias(m, rne(m, passive.passive(m, com_vel(m, d))))


# mjx.forward's stages after the kinematics, in its order (fwd_velocity this module's)
_STAGES = (smooth.com_pos, smooth.camlight, smooth.tendon, smooth.crb, smooth.tendon_armature, smooth.factor_m,
           collision_driver.collision, constraint.make_constraint, smooth.transmission, sensor.sensor_pos,
           fwd_velocity, sensor.sensor_vel, mjx_forward.fwd_actuation, mjx_forward.fwd_acceleration)
# The jax.named_scope of each part of step: for profiles and bench.hlo.hlo_executed.
SCOPES = ("kinematics", *(s.__name__ for s in _STAGES), "integrate")


def forward(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.forward``: MJX's stages in its order, :func:`kinematics` first, :func:`fwd_velocity` for its own."""
    with jax.named_scope("kinematics"):
        d = kinematics(m, d)
    for stage in _STAGES:
        with jax.named_scope(stage.__name__):
            d = stage(m, d)
    if d._impl.efc_J.size == 0:
        return d.replace(qacc=d.qacc_smooth)
    return sensor.sensor_acc(m, solver.solve(m, d))


def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.step``: :func:`forward`, then the model's integrator (Euler or implicitfast)."""
    d = forward(m, d)
    with jax.named_scope("integrate"):
        if int(m.opt.integrator) == mujoco.mjtIntegrator.mjINT_EULER:
            return mjx_forward.euler(m, d)
        return mjx_forward.implicit(m, d)
