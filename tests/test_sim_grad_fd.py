"""jax.grad through one control step of the real MJX writer (IK + 5 x mjx.step), against central differences.

The default-CI twin of ``test_sim_training.py::test_mjx_grad_matches_finite_differences`` (slow: a
whole policy query through the reservoir): here no policy, one arm, one control step, in float64
(``jax.enable_x64`` as a context, so no other test sees x64), w.r.t. 16 inputs: the waypoint (2),
an offset of the arm's joint positions (7) and its joint velocities (7). The loss reads the pen
(through IK, the position servos, the implicit integrator and the pen-tip kinematics) and the final
joint velocities, so every path of the step's reverse pass is in the gradient.

Tolerance: float64 central differences at eps = 1e-6 agree with jax.grad to ~3e-6 (relative L2 error,
the worst of the three input blocks, whose gradients differ by 1e3 in scale); the bound is 1e-4. A
flipped sign is off by 2, a 2x scaling by 1, a sign flipped on one block alone by 2: the test shows
each of them fails the same bound.

The start state comes from CPU MuJoCo (mink IK onto the board, ``mj_forward``, ``mjx.put_data``)
instead of a jitted ``Writer.reset``, which would add its own compile to this test's time.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import robots
from esl_mjx.sim import writer as sim_writer
from esl_mjx.sim.mink_ik import MinkIK
from finite_differences import along_axes

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

START = np.array([-30.0, 10.0])  # LASA units: on the board, near the S's start
RTOL = 1e-4  # relative L2 error of jax.grad vs central differences (measured ~2e-6)
XLA_FAST_COMPILE = {"xla_backend_optimization_level": 0}  # same numbers, a fraction of the CPU compile time


BLOCKS = (slice(0, 2), slice(2, 9), slice(9, 16))  # waypoint, joint positions, joint velocities


def _rel(g, ref):
    """The worst relative L2 error over the input blocks (whose gradients differ by 1e3 in scale)."""
    g = np.asarray(g)
    return max(float(np.linalg.norm(g[b] - ref[b]) / np.linalg.norm(ref[b])) for b in BLOCKS)


def _start_state(env, dtype):
    """The writer's reset state at ``START`` (pen on the board, arm at rest), built on the CPU."""
    c = env.config
    target = np.asarray(c.mapping.to_board(jnp.asarray(START)), np.float64)
    q, err = MinkIK(env.mj_model, config=c.ik).solve(robots.HOME_QPOS, target)
    md = mujoco.MjData(env.mj_model)
    md.qpos[:], md.ctrl[:] = q, q
    mujoco.mj_forward(env.mj_model, md)
    tip = jnp.asarray(md.site_xpos[env.site_id], dtype)
    f = jnp.asarray(False)
    return sim_writer.WriterState(
        data=mjx.put_data(env.mj_model, md), q_ref=jnp.asarray(q, dtype), target=jnp.asarray(target, dtype),
        pen=c.mapping.to_lasa(tip), rng=jax.random.key(3),
        metrics=dict(ik_error=jnp.asarray(err, dtype), pen_height=tip[2] - c.mapping.board_height, unreachable=f,
                     invalid_waypoint=f))  # fmt: skip


def test_grad_through_one_writer_step_matches_central_differences():
    env = sim_writer.get_writer(sim_writer.default_config())
    with jax.enable_x64(True):
        to64 = lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating) else a
        params = jax.tree.map(to64, env.params(qpos_noise=0.002))  # joint noise on (fixed key): its path too
        s0 = _start_state(env, jnp.float64)
        assert s0.data.qpos.dtype == jnp.float64 and float(s0.metrics["ik_error"]) < 1e-3
        rng = np.random.default_rng(0)
        w_pen, w_vel = jnp.asarray([0.7, -1.3]), jnp.asarray(rng.normal(size=7))

        def loss(x, s0):  # x: waypoint offset (2), qpos offset (7), qvel (7)
            s = s0.replace(data=s0.data.replace(qpos=s0.data.qpos + x[2:9], qvel=x[9:16]))
            s = env.step(params, s, jnp.asarray(START) + x[:2])
            return w_pen @ s.pen + 0.1 * jnp.sum((s.pen - START) ** 2) + 1e-2 * (w_vel @ s.data.qvel)

        x0 = jnp.asarray(np.concatenate([[0.8, -0.5], rng.normal(0, 0.01, 7), rng.normal(0, 0.05, 7)]))
        vg = jax.jit(jax.value_and_grad(loss)).lower(x0, s0).compile(XLA_FAST_COMPILE)  # one compile: values too
        g = np.asarray(vg(x0, s0)[1])
        fd = along_axes(lambda x: vg(jnp.asarray(x), s0)[0], np.asarray(x0), 1e-6)
    assert np.all(np.isfinite(g)) and np.abs(g[:2]).min() > 1e-3 and np.abs(g[2:]).max() > 1e-2  # not vacuous
    assert _rel(g, fd) < RTOL, (g, fd)
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=1e-6 * np.abs(fd).max())
    # The bound catches the errors it is there for: a flipped sign, a 2x or 0.5x scaling, one
    # input block's sign flipped (the waypoint path alone, the state path alone).
    flip_wp, flip_state = g * np.r_[-np.ones(2), np.ones(14)], g * np.r_[np.ones(2), -np.ones(14)]
    for wrong in (-g, 2 * g, 0.5 * g, flip_wp, flip_state):
        assert _rel(wrong, fd) > 100 * RTOL
        with pytest.raises(AssertionError):
            np.testing.assert_allclose(wrong, fd, rtol=1e-3, atol=1e-6 * np.abs(fd).max())
