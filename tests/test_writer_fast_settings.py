"""The writer's speed knobs against its reference settings: one IK iteration, fewer physics substeps.

``SimConfig.ik_iterations`` / ``.timestep`` (``train.sim --ik-iterations/--timestep``) train on a
cheaper writer. The IK part is exact to check without physics: the writer warm-starts each control
step's IK from the previous solution (``q_ref``), never from the simulated joints, so the sequence
of position targets along a drawing depends only on the waypoints. Both sequences run in one scan
(one compile). The physics knob needs whole replays (two MJX compiles): slow-marked.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import robots
from esl_mjx.data import lasa
from esl_mjx.sim import ik
from esl_mjx.sim import writer as sim_writer
from esl_mjx.sim.mink_ik import MinkIK

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0


def test_one_ik_iteration_tracks_the_s_like_two():
    env = sim_writer.get_writer(sim_writer.default_config())
    c = env.config
    demo = lasa.load("S").pos[0]  # (1000, 2)
    targets = jnp.asarray(c.mapping.to_board(jnp.asarray(demo, jnp.float32)))  # (1000, 3)
    q0, _ = MinkIK(env.mj_model, config=c.ik).solve(robots.HOME_QPOS, np.asarray(targets[0], np.float64))
    problem = env.params().problem

    def track(q0, targets):
        def body(qs, t):  # the writer's IK of one control step, at 1 and at 2 iterations
            q1, q2 = ik.solve(qs[0], t, problem, c.ik, 1)[0], ik.solve(qs[1], t, problem, c.ik, 2)[0]
            return (q1, q2), (ik.site_pose(problem, q1)[0], ik.site_pose(problem, q2)[0])

        return jax.lax.scan(body, (q0, q0), targets)[1]

    q0 = jnp.asarray(q0, jnp.float32)
    fast = jax.jit(track).lower(q0, targets).compile({"xla_backend_optimization_level": 0})  # compile: 3x less
    tip1, tip2 = (np.asarray(a, np.float64) for a in fast(q0, targets))
    gap = np.linalg.norm(tip1 - tip2, axis=1)  # (1000,) metres
    err1 = np.linalg.norm(tip1 - np.asarray(targets), axis=1)
    assert gap.max() < 1e-5, gap.max()  # 10 µm (measured 1.7 µm; 1.5 µm at the pen after the physics)
    assert err1.max() < 2e-5, err1.max()  # one iteration still puts the tip on every target (measured 3.4 µm)
    assert gap.max() > 1e-8  # the two settings do differ: the bound compares something


@pytest.mark.slow
@pytest.mark.parametrize("overrides,tol", [(dict(ik_iterations=1), 1e-3), (dict(timestep=0.005), 0.1),
                                           (dict(ik_iterations=1, timestep=0.005), 0.1)])
def test_fast_writer_replays_the_demos_like_the_reference(overrides, tol):
    """Pen traces (LASA units, 1 unit = 3 mm) of 7 demos x 241 points; measured at 1000 points:
    4.8e-4 (IK), 0.038 (2 substeps) and 0.038 (both)."""
    from esl_mjx.sim.benchmarks import writer_agreement

    demos = lasa.load("S").pos[:, :241]
    a = writer_agreement(sim_writer.get_writer(sim_writer.default_config()),
                         sim_writer.Writer(sim_writer.default_config(**overrides)), demos)
    assert 1e-7 < a["max_pen_diff"] < tol, a
