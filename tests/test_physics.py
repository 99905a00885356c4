"""The writer's physics step against MJX's own (mjx.kinematics, mjx.step) and CPU MuJoCo's mj_step."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import robots
from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim import physics

FIELDS = ("xpos", "xmat", "xipos", "ximat", "xanchor", "xaxis", "geom_xpos", "geom_xmat", "site_xpos", "site_xmat")


@pytest.fixture(scope="module")
def model():
    return robots.load_model(visual_meshes=False)


def _state(model, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.5, model.nq), rng.normal(0, 0.5, model.nv), rng.normal(0, 0.3, model.nu)


def test_kinematics_equals_mjx(model):
    mx = mjx.put_model(model)
    qpos, qvel, ctrl = _state(model, 0)
    d = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos, jnp.float32))
    ref, ours = jax.jit(mjx.kinematics)(mx, d), jax.jit(physics.kinematics)(mx, d)
    for f in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(ours, f)), np.asarray(getattr(ref, f)), atol=1e-6, err_msg=f)
    q, r = np.asarray(ours.xquat), np.asarray(ref.xquat)  # a quaternion and its negative: one rotation
    np.testing.assert_allclose(np.minimum(np.abs(q - r), np.abs(q + r)).max(), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)  # unit quaternions
    assert np.all(q[:, 0] >= 0)  # the sign the docstring promises


def test_kinematics_equals_cpu_mujoco_in_float64(model):
    qpos, _, _ = _state(model, 1)
    ref = mujoco.MjData(model)
    ref.qpos[:] = qpos
    mujoco.mj_kinematics(model, ref)
    with jax.enable_x64(True):
        mx = mjx.put_model(model)
        ours = jax.jit(physics.kinematics)(mx, mjx.make_data(mx).replace(qpos=jnp.asarray(qpos)))
        for f in FIELDS:
            want = getattr(ref, f).reshape(np.shape(getattr(ours, f)))
            np.testing.assert_allclose(np.asarray(getattr(ours, f)), want, atol=1e-12, err_msg=f)


def test_velocity_stages_equal_mjx_in_float64(model):
    from mujoco.mjx._src import smooth

    qpos, qvel, ctrl = _state(model, 3)
    with jax.enable_x64(True):
        mx = mjx.put_model(model)
        d = mjx.forward(mx, mjx.make_data(mx).replace(qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel)))
        for ours, ref, fields in ((physics.com_vel, smooth.com_vel, ("cvel", "cdof_dot")),
                                  (physics.rne, smooth.rne, ("qfrc_bias",))):
            a, b = jax.jit(ours)(mx, d), jax.jit(ref)(mx, d)
            for f in fields:
                assert np.abs(np.asarray(getattr(b, f))).max() > 0.1, f  # not a vacuous comparison
                np.testing.assert_allclose(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), atol=1e-12, err_msg=f)


def test_steps_equal_mjx_steps_in_float64(model):
    """25 steps of 2 ms; MJX's implicitfast itself differs from CPU MuJoCo's by ~4e-5 rad per step here,
    so MJX is the reference for the dynamics and CPU MuJoCo for the kinematics (above)."""
    qpos, qvel, ctrl = _state(model, 1)
    with jax.enable_x64(True):
        mx = mjx.put_model(model)
        d = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel), ctrl=jnp.asarray(ctrl))
        ours, ref = jax.jit(physics.step), jax.jit(mjx.step)
        a = b = d
        for _ in range(25):
            a, b = ours(mx, a), ref(mx, b)
        np.testing.assert_allclose(np.asarray(a.qpos), np.asarray(b.qpos), atol=1e-12)
        np.testing.assert_allclose(np.asarray(a.qvel), np.asarray(b.qvel), atol=1e-10)
    assert np.abs(np.asarray(a.qpos) - qpos).max() > 1e-3  # the arm moved


def test_step_equals_mjx_step_in_float32(model):
    mx = mjx.put_model(model)
    qpos, qvel, ctrl = _state(model, 2)
    d = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32),
                                  ctrl=jnp.asarray(ctrl, jnp.float32))
    a, b = jax.jit(physics.step)(mx, d), jax.jit(mjx.step)(mx, d)
    np.testing.assert_allclose(np.asarray(a.qpos), np.asarray(b.qpos), atol=1e-6)
    np.testing.assert_allclose(np.asarray(a.qvel), np.asarray(b.qvel), atol=1e-5)


@pytest.mark.parametrize("xml,match", [
    ('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>', "at most one hinge"),
    ('<mujoco><option integrator="RK4"/><worldbody><body><joint type="hinge"/><geom size="0.1"/></body>'
     '</worldbody></mujoco>', "integrator"),
    ('<mujoco><worldbody><body mocap="true"><geom size="0.1"/></body></worldbody></mujoco>', "mocap"),
])
def test_models_it_does_not_cover_are_refused(xml, match):
    with pytest.raises(InvalidConfigError, match=match):
        physics.check_model(mujoco.MjModel.from_xml_string(xml))
