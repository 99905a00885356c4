"""The arm draws what the policy draws on LASA: every policy kind through an ideal writer, and
position-only policies (the FF contract) through the real MJX writer.

On LASA a policy is fed its chunk's last point (:mod:`esl_mjx.learn.rollout`); on the arm it is fed
the pen (:mod:`esl_mjx.sim.closed_loop`). With a writer that puts the pen exactly where asked the two
drawings must be the same. With the MJX Panda they differ by the writer's tracking error only if the
pen is where it was asked *when* it was asked: a policy that keeps no state restarts every chunk
from the pen, so a pen that trails its waypoints puts the drawing further behind at every query
(:mod:`esl_mjx.sim.writer`, velocity feedforward).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.metrics import frechet
from esl_mjx.data.windows import CHUNK, fit_normaliser
from esl_mjx.learn.config import MODELS, ReservoirConfig, RunConfig
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.rollout import make_rollout, rollout
from esl_mjx.models.policy import Policy, with_temporal_ensembling
from esl_mjx.sim.closed_loop import sim_queries
from esl_mjx.sim.point_writer import PointWriter
from esl_mjx.sim.programs import SimPrograms

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

POINTS = 145  # 3 queries of 48 (6 of 24 for FF + Ens)
REPLAY_BOUND = 0.5  # Fréchet of a demo replayed through IK + MJX at sigma 0 (tests/test_writer.py)


@pytest.fixture(scope="module")
def demos():
    return lasa.load("S").pos.astype(np.float32)


def _moving_policy(model, demos):
    """A small policy of ``model`` whose chunks move: its initial parameters (an ESN's readout starts
    at zero) plus Gaussian noise."""
    cfg = RunConfig(model=model, hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    leaves, tree = jax.tree.flatten(params["trainable"])
    keys = jax.random.split(jax.random.key(7), len(leaves))
    noisy = [x + 0.3 * jax.random.normal(k, x.shape, x.dtype) for x, k in zip(leaves, keys)]
    return policy, dict(params, trainable=jax.tree.unflatten(tree, noisy)), cfg


@pytest.mark.parametrize("model", MODELS)
def test_ideal_writer_draws_the_lasa_drawing(model, demos):
    """The evaluation's own compiled loop (``eval.sim``, the study) with a pen that goes exactly where
    asked (PointWriter, gain 1, no noise) gives the LASA closed-loop drawing, waypoints and pen."""
    policy, params, cfg = _moving_policy(model, demos)
    writer = PointWriter()
    q = sim_queries(POINTS, policy.stride)
    loop, _ = SimPrograms(writer).closed_loop(policy, cfg, q)
    starts = jnp.asarray(demos[:3, 0])
    tr = loop(params, writer.params(qpos_noise=0.0, gain=1.0), jax.random.split(jax.random.key(0), 3), starts)
    ref = np.asarray(make_rollout(policy, q, noisy=False)(params, starts))  # (3, 1 + q stride, 2)
    assert np.abs(ref - ref[:, :1]).max() > 1.0  # the drawing moves: the comparison is not vacuous
    np.testing.assert_allclose(np.asarray(tr.pen), ref, atol=1e-4, rtol=0)
    np.testing.assert_allclose(np.asarray(tr.waypoints), ref[:, 1:], atol=1e-4, rtol=0)
    assert bool(tr.valid.all())


def _follower(demo) -> tuple:
    """The FF contract in closed form: from a position, the ``CHUNK`` demo points after the demo's
    nearest point (held at its end), no state. Fed its own last point it draws the demo exactly."""
    demo = jnp.asarray(demo)

    def step(params, carry, pos):
        i = jnp.argmin(jnp.sum((demo - pos[..., None, :]) ** 2, axis=-1), axis=-1)
        return carry, demo[jnp.minimum(i[..., None] + 1 + jnp.arange(CHUNK), demo.shape[0] - 1)]

    return (lambda params, batch: jnp.zeros((*batch, 0))), step


@pytest.fixture(scope="module")
def mjx_writer():
    """The real writer's reset and step, jitted once for every policy below (a Python loop of queries)."""
    from esl_mjx.sim import writer

    env = writer.get_writer(writer.default_config())
    return env, jax.jit(env.reset), jax.jit(env.step), env.params(qpos_noise=0.0)


@pytest.mark.parametrize("kind", ["ff", "ff_ens"])
def test_mjx_arm_draws_a_position_only_policy_within_the_replay_bound(kind, demos, mjx_writer):
    """A policy that keeps no state and draws demo 0 exactly on LASA (:func:`_follower`; ``ff_ens``: the
    same under the library's ACT ensembling, period 24) is drawn by the MJX Panda at sigma 0 within the
    writer's replay error bound of that drawing: Fréchet <= 0.5, the bound a demo replayed through
    IK + MJX meets (tests/test_writer.py). A pen trailing its waypoints by the servos' lag (5 control
    steps) would restart every chunk that far back: 2.3 (ff) and 3.6 (ff_ens) after 145 points."""
    init, step = _follower(demos[0])
    policy = Policy("ff", init, step, CHUNK) if kind == "ff" else with_temporal_ensembling(init, step, 24, 0.01)
    env, reset, wstep, wp = mjx_writer
    q = sim_queries(POINTS, policy.stride)
    start = jnp.asarray(demos[0, 0])
    ref = rollout(policy, {}, start, q)
    np.testing.assert_allclose(np.asarray(ref), demos[0, : 1 + q * policy.stride], atol=1e-5)  # exact on LASA
    pstep = jax.jit(policy.policy_step)
    state, carry = reset(wp, jax.random.key(0), start), policy.init_carry({}, ())
    pens = [state.pen]
    for _ in range(q):  # the closed loop of esl_mjx.sim.closed_loop, one jitted writer step at a time
        carry, chunk = pstep({}, carry, state.pen)
        for k in range(policy.stride):
            state = wstep(wp, state, chunk[k])
            pens.append(state.pen)
    pen = jnp.stack(pens)
    assert not bool(state.metrics["unreachable"]) and not bool(state.metrics["invalid_waypoint"])
    assert float(frechet(pen, ref)) <= REPLAY_BOUND
    assert float(jnp.linalg.norm(pen[-1] - ref[-1])) <= REPLAY_BOUND  # not behind at the end either
