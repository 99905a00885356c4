"""JAX IK vs mink: one step to 1e-6 (x64), convergence on 100 board targets, limits, grad vs FD."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import robots
from esl_mjx.sim import ik
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.mink_ik import MinkIK
from finite_differences import along_axes

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

CFG = ik.IKConfig()


@pytest.fixture(scope="module")
def model():
    return robots.load_model(visual_meshes=False)


@pytest.fixture(scope="module")
def problem(model):
    return ik.make_problem(model, robots.PEN_TIP_SITE, robots.HOME_QPOS, robots.PEN_DOWN)


@pytest.fixture(scope="module")
def mink_ik(model):
    return MinkIK(model, config=CFG)


def _board_targets(n, seed):
    rng = np.random.default_rng(seed)
    xy = np.stack([rng.uniform(0.3, 0.6, n), rng.uniform(-0.3, 0.3, n)], 1)
    return np.concatenate([xy, np.full((n, 1), BoardMapping().z)], 1)  # (n, 3)


def test_one_step_matches_mink_without_active_limits(model, problem, mink_ik):
    rng = np.random.default_rng(1)
    qs = robots.HOME_QPOS + rng.normal(0, 0.15, (20, 7))  # (20, 7)
    targets = _board_targets(20, 2)
    with jax.enable_x64(True):
        prob = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), problem)
        step = jax.jit(jax.vmap(lambda q, t: ik.ik_step(q, t, prob, CFG)[0]))
        ours = np.asarray(step(jnp.asarray(qs), jnp.asarray(targets)))
    ref = np.stack([mink_ik.step(q, t, limits=False) for q, t in zip(qs, targets)])
    ref_lim = np.stack([mink_ik.step(q, t, limits=True) for q, t in zip(qs, targets)])
    np.testing.assert_allclose(ref, ref_lim, atol=1e-9)  # no limit is active at these steps
    assert np.abs(ref - qs).max() > 0.05  # the steps are not trivial
    np.testing.assert_allclose(ours, ref, atol=1e-6)


@pytest.fixture(scope="module")
def solve32(model, problem):
    fn = jax.jit(jax.vmap(lambda q0, t: ik.solve(q0, t, problem, CFG, 30), (None, 0)))
    return fn


FAR = np.array([[1.5, 0.0, 0.25], [0.1, 0.0, -0.5]])  # beyond the arm's reach


@pytest.fixture(scope="module")
def solved(solve32):
    """One batched solve (one compile): 100 board targets, then the 2 unreachable ones."""
    targets = np.concatenate([_board_targets(100, 3), FAR])
    q, err = solve32(jnp.asarray(robots.HOME_QPOS, jnp.float32), jnp.asarray(targets, jnp.float32))
    return targets, np.asarray(q), np.asarray(err)


def test_both_reach_100_random_board_targets(model, mink_ik, solved):
    targets, q, err = (a[:100] for a in solved)
    assert float(err.max()) < 1e-3, float(err.max())
    ref_err = np.array([mink_ik.solve(robots.HOME_QPOS, t, iterations=50, tol=1e-5)[1] for t in targets])
    assert ref_err.max() < 1e-3, ref_err.max()
    # Ours satisfies the limits and agrees with mink's kinematics on where the tip is.
    lo, hi = model.jnt_range.T
    assert np.all(np.asarray(q) >= lo - 1e-6) and np.all(np.asarray(q) <= hi + 1e-6)
    tips = np.stack([mink_ik.site_position(qi) for qi in np.asarray(q, np.float64)])
    np.testing.assert_array_less(np.linalg.norm(tips - targets, axis=1), 1e-3)


def test_limits_hold_and_unreachable_targets_stay_visible(model, solved):
    _, q, err = (a[100:] for a in solved)
    assert np.all(np.isfinite(q))
    assert float(err.min()) > 0.05  # a large residual, never a NaN
    lo, hi = model.jnt_range.T
    assert np.all(np.asarray(q) >= lo - 1e-5) and np.all(np.asarray(q) <= hi + 1e-5)


def test_grad_through_ik_matches_finite_differences(model, problem):
    q0 = robots.HOME_QPOS + 0.05
    with jax.enable_x64(True):
        prob = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), problem)
        w = jnp.asarray(np.random.default_rng(4).normal(size=7))

        def loss(target):  # a scalar of the joint solution after 3 DLS steps
            q, _ = ik.solve(jnp.asarray(q0), target, prob, CFG, 3)
            return jnp.sum(w * q) + jnp.sum(q**2)

        t0 = jnp.asarray([0.5, 0.1, 0.25])
        vg = jax.jit(jax.value_and_grad(loss))  # one compile for the gradient and the values
        g = np.asarray(vg(t0)[1])
        fd = along_axes(lambda t: vg(jnp.asarray(t))[0], t0, 1e-6)
    assert np.abs(g).max() > 1e-2
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_invalid_config():
    with pytest.raises(InvalidConfigError, match="gain"):
        ik.IKConfig(gain=1.5)
    with pytest.raises(InvalidConfigError, match="posture_cost"):
        ik.IKConfig(posture_cost=-1.0)
