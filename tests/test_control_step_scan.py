"""The writer's scanned control step (esl_mjx.sim.benchmarks.control_steps, what bench.control_step times)
against a Python loop of single steps."""

import jax
import numpy as np
import pytest

from esl_mjx.sim.benchmarks import arm_batch, control_steps

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

XLA_FAST_COMPILE = {"xla_backend_optimization_level": 0}


def test_scanned_forward_equals_a_loop_of_single_steps():
    from esl_mjx.sim.writer import build_writer

    writer = build_writer()
    params = writer.params(qpos_noise=0.01)
    state, waypoints = arm_batch(writer, params, batch=2, scan=3)  # (3, 2, 2)
    forward, _ = control_steps(writer)
    # both programs without XLA's backend (LLVM) optimisations: the same numbers, a fraction of the compile
    final, pens = jax.jit(forward).lower(params, state, waypoints).compile(XLA_FAST_COMPILE)(params, state, waypoints)
    step = jax.jit(jax.vmap(writer.step, (None, 0, 0))).lower(params, state, waypoints[0]).compile(XLA_FAST_COMPILE)
    s, loop = state, []
    for wp in waypoints:
        s = step(params, s, wp)
        loop.append(s.pen)
    # float32 rounding only: the two programs fuse differently (pens ~40 LASA units, an ulp ~4e-6)
    np.testing.assert_allclose(np.asarray(pens), np.stack(loop), rtol=2e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(final.data.qpos), np.asarray(s.data.qpos), rtol=0, atol=1e-6)
    assert np.abs(np.asarray(pens[-1]) - np.asarray(state.pen)).max() > 1e-3  # the arms did move
