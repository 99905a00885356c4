"""The closed-form chain kinematics against CPU MuJoCo (mj_kinematics, mj_jacSite) and autodiff."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import robots
from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim import chain


@pytest.fixture(scope="module")
def model():
    return robots.load_model(visual_meshes=False)


def _mujoco(model, q):
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robots.PEN_TIP_SITE)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, d, jacp, jacr, sid)
    return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy(), jacp, jacr


def test_pose_and_jacobian_match_mujoco_in_float64(model):
    c = chain.make_chain(model, robots.PEN_TIP_SITE)
    qs = robots.HOME_QPOS + np.random.default_rng(0).normal(0, 0.6, (8, 7))
    with jax.enable_x64(True):
        f = jax.jit(chain.site_pose)
        for q in qs:
            ours = f(c, jnp.asarray(q, jnp.float64))
            for a, b in zip(ours, _mujoco(model, q)):
                np.testing.assert_allclose(np.asarray(a), b, atol=1e-12)


def test_float32_pose_is_within_rounding_of_mujoco(model):
    c = chain.make_chain(model, robots.PEN_TIP_SITE)
    q = robots.HOME_QPOS + 0.3
    pos, rot, _, _ = jax.jit(chain.site_pose)(c, jnp.asarray(q, jnp.float32))
    ref_pos, ref_rot, _, _ = _mujoco(model, q)
    np.testing.assert_allclose(np.asarray(pos), ref_pos, atol=2e-6)
    np.testing.assert_allclose(np.asarray(rot), ref_rot, atol=2e-6)


def test_jacobian_is_the_derivative_of_the_position(model):
    c = chain.make_chain(model, robots.PEN_TIP_SITE)
    with jax.enable_x64(True):
        q = jnp.asarray(robots.HOME_QPOS - 0.2, jnp.float64)
        jac = jax.jacfwd(lambda q: chain.site_pose(c, q)[0])(q)
        np.testing.assert_allclose(np.asarray(jac), np.asarray(chain.site_pose(c, q)[2]), atol=1e-12)


def test_chains_other_than_hinges_are_refused():
    free = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="0.1"/>'
                                          '<site name="s"/></body></worldbody></mujoco>')
    with pytest.raises(InvalidConfigError, match="not a hinge"):
        chain.make_chain(free, "s")
    with pytest.raises(InvalidConfigError, match="'nope'"):
        chain.make_chain(free, "nope")
