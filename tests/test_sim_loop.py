"""The closed loop through the simulator: scanned drawing vs a Python loop of writer.step + policy_step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.sim import closed_loop as sim_loop
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.config import MODELS, ReservoirConfig, RunConfig
from esl_mjx.data.windows import fit_normaliser
from point_writer import PointWriter

POINTS = 97  # 2 queries of 48 (4 of 24 for FF + Ens)


@pytest.fixture(scope="module")
def demos():
    return lasa.load("S").pos.astype(np.float32)


def _policy(model, demos, n=64):
    cfg = RunConfig(model=model, hidden=16, reservoir=ReservoirConfig(n_nodes=n, connectivity=0.1))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    return policy, params


@pytest.mark.parametrize("model", MODELS)
def test_scan_matches_python_loop_for_every_model(model, demos):
    env = PointWriter()
    wp = env.params(qpos_noise=0.2)
    policy, params = _policy(model, demos)
    q = sim_loop.sim_queries(POINTS, policy.stride)
    keys = jax.random.split(jax.random.key(3), 2)
    tr = sim_loop.make_closed_loop(policy, env, q)(params, wp, keys, jnp.asarray(demos[:2, 0]))
    assert tr.pen.shape == (2, 1 + q * policy.stride, 2)
    for i in range(2):
        ref = sim_loop.python_closed_loop(policy, env, params, wp, keys[i], jnp.asarray(demos[i, 0]), q)
        np.testing.assert_allclose(np.asarray(tr.pen[i]), np.asarray(ref), atol=2e-4, rtol=1e-5)
    assert bool(tr.valid.all())


def test_policy_is_fed_the_simulated_pen_not_its_prediction(demos):
    """The second chunk is the policy's answer to the arm's pen, which differs from its own last waypoint."""
    env = PointWriter()
    wp = env.params(qpos_noise=0.5, gain=0.3)
    policy, params = _policy("esl", demos)
    key = jax.random.key(0)
    tr = jax.jit(lambda p, w, k, s: sim_loop.closed_loop(policy, env, p, w, k, s, 2))(params, wp, key,
                                                                                    jnp.asarray(demos[0, 0]))
    carry, c0 = policy.policy_step(params, policy.init_carry(params, ()), jnp.asarray(demos[0, 0]))
    _, from_pen = policy.policy_step(params, carry, tr.pen[48])
    _, from_pred = policy.policy_step(params, carry, c0[47])
    np.testing.assert_allclose(np.asarray(tr.waypoints[48:]), np.asarray(from_pen[:48]), atol=1e-4)
    assert float(jnp.abs(tr.pen[48] - c0[47]).max()) > 0.1  # the arm lags: the two inputs differ
    assert float(jnp.abs(from_pen - from_pred).max()) > 1e-4


def test_remat_changes_nothing_forward(demos):
    env = PointWriter()
    policy, params = _policy("ff_ens", demos)
    keys = jax.random.split(jax.random.key(1), 2)
    a = sim_loop.make_closed_loop(policy, env, 4, remat=True)(params, env.params(0.1), keys, jnp.asarray(demos[:2, 0]))
    b = sim_loop.make_closed_loop(policy, env, 4, remat=False)(params, env.params(0.1), keys, jnp.asarray(demos[:2, 0]))
    np.testing.assert_array_equal(np.asarray(a.pen), np.asarray(b.pen))


def test_diverging_arm_is_flagged_and_alone(demos):
    env = PointWriter()
    policy, params = _policy("esl", demos)
    starts = jnp.asarray(np.stack([demos[0, 0], demos[1, 0] + np.array([5000.0, 0.0], np.float32)]))
    tr = sim_loop.make_closed_loop(policy, env, 2)(params, env.params(0.0), jax.random.split(jax.random.key(0), 2),
                                                   starts)
    assert tr.valid.tolist() == [True, False] and not bool(tr.finite[1])
    assert bool(jnp.all(jnp.isfinite(tr.pen[0])))


def test_sim_queries():
    assert sim_loop.sim_queries(1000, 48) == 21 and sim_loop.sim_queries(1000, 24) == 42
    with pytest.raises(InvalidConfigError, match="points=1"):
        sim_loop.sim_queries(1, 48)


@pytest.mark.slow
def test_mjx_scan_matches_python_loop_over_writer_step(demos):
    """The real writer (MJX + IK + joint noise): ~3 min of compiles on the 2-core CPU."""
    from esl_mjx.sim import writer

    env = writer.get_writer(writer.default_config())
    wp = env.params(qpos_noise=0.005)
    policy, params = _policy("esl", demos, n=100)
    keys = jax.random.split(jax.random.key(0), 2)
    starts = jnp.asarray(np.stack([demos[0, 0], np.array([400.0, 0.0], np.float32)]))  # 2nd: off the board
    tr = sim_loop.make_closed_loop(policy, env, 1)(params, wp, keys, starts)
    ref = sim_loop.python_closed_loop(policy, env, params, wp, keys[0], starts[0], 1)
    np.testing.assert_allclose(np.asarray(tr.pen[0]), np.asarray(ref), atol=1e-3)
    assert tr.valid.tolist() == [True, False]
    # Tracking accuracy itself is tested on a demo replay (test_writer: Fréchet < 0.5); here the
    # barely trained policy's first waypoints lie ~25 units from the pen's start, which the servos
    # (~6 control steps of lag) cannot reach within one 48-step chunk, so no bound on |pen - waypoint|.
