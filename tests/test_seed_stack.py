"""Seeds stacked in one program (esl_mjx.sim.seed_stack) against each seed's own step in a Python loop,
the lr-0 step against the start exactly, and one device against four forced host devices."""

import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import OptimiserConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.training import init_train_state, make_optimizer
from esl_mjx.sim import seed_stack as ss
from esl_mjx.sim import training as sim_training
from esl_mjx.sim.point_writer import PointWriter

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

ROOT = pathlib.Path(__file__).resolve().parents[1]
POINTS, SEEDS = 97, (0, 2)  # ELL widths 14 and 12 (transposes 13 and 12): the padding is exercised


def _seed_setup(seed, lr_peak=1e-3):
    demos = lasa.load("S").pos.astype(np.float32)
    cfg = RunConfig(model="esl", seed=seed, hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                    optimiser=OptimiserConfig(lr_init=lr_peak, lr_peak=lr_peak, lr_end=lr_peak))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    tx = make_optimizer(cfg)
    state = init_train_state(cfg, params["trainable"], tx, sim_training.NOISE_STREAM)
    return demos, policy, params, tx, state


@pytest.fixture(scope="module")
def seeds():
    out = [_seed_setup(s) for s in SEEDS]
    widths = [o[2]["fixed"]["indices"].shape[-1] for o in out]
    assert len(set(widths)) > 1, widths
    return out


def _batches(demos, step):
    return [sim_training.make_batch(demos, 4, POINTS, jax.random.fold_in(jax.random.key(s), step)) for s in SEEDS]


def test_stacked_steps_equal_each_seeds_own_steps(seeds):
    env = PointWriter()
    wp = env.params(0.1)
    setup = sim_training.SimSetup(seeds[0][1], env, seeds[0][3], 2, True)
    one = jax.jit(sim_training.train_step, static_argnames="setup")
    own = [o[4] for o in seeds]
    shared = [{"fixed": o[2]["fixed"], "norm": o[2]["norm"]} for o in seeds]
    programs = ss.SeedPrograms()
    stacked, params = ss.stack(own), ss.stack(shared)
    for step in range(3):
        batches = _batches(seeds[0][0], step)
        ref = [one(own[i], shared[i], wp, batches[i], setup=setup) for i in range(len(SEEDS))]
        own = [r[0] for r in ref]
        stacked, m = programs.train_step(stacked, params, wp, ss.stack(batches), setup=setup)
        for i in range(len(SEEDS)):
            np.testing.assert_allclose(float(m["loss"][i]), float(ref[i][1]["loss"]), rtol=1e-5)
            for a, b in zip(jax.tree.leaves(ss.unstack(stacked, i).trainable), jax.tree.leaves(own[i].trainable)):
                np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-7)
    loss, _ = programs.batch_loss(stacked.trainable, params, wp, ss.stack(_batches(seeds[0][0], 9)), setup=setup)
    for i in range(len(SEEDS)):
        ref, _ = sim_training.batch_loss(own[i].trainable, shared[i], wp, _batches(seeds[0][0], 9)[i], setup)
        np.testing.assert_allclose(float(loss[i]), float(ref), rtol=1e-5)


def test_learning_rate_zero_leaves_every_seed_exactly_where_it_started():
    runs = [_seed_setup(s, lr_peak=0.0) for s in SEEDS]
    env = PointWriter()
    setup = sim_training.SimSetup(runs[0][1], env, runs[0][3], 2, True)
    start = ss.stack([r[4] for r in runs])
    state = jax.tree.map(jnp.copy, start)
    params = ss.stack([{"fixed": r[2]["fixed"], "norm": r[2]["norm"]} for r in runs])
    programs = ss.SeedPrograms()
    for step in range(2):
        state, m = programs.train_step(state, params, env.params(0.1), ss.stack(_batches(runs[0][0], step)),
                                       setup=setup)
        assert np.all(np.asarray(m["grad_norm"]) > 0)  # there was a gradient to ignore
    for a, b in zip(jax.tree.leaves(state.trainable), jax.tree.leaves(start.trainable)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_stack_refuses_leaves_that_differ_beyond_the_ell_width():
    with pytest.raises(InvalidConfigError, match=r"\['w'\].*only the ELL widths"):
        ss.stack([{"w": jnp.ones((2, 3))}, {"w": jnp.ones((2, 4))}])
    with pytest.raises(InvalidConfigError, match="structure"):
        ss.stack([{"w": jnp.ones(2)}, {"v": jnp.ones(2)}])
    with pytest.raises(InvalidConfigError, match="arm axis"):
        ss.shard_seeds({"a": jnp.ones((2, 4, 1)), "b": jnp.ones((2, 3, 1))}, None)


_SHARDED = r"""
import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2])
import jax, numpy as np
assert len(jax.devices()) == 4, jax.devices()
from test_seed_stack import SEEDS, _batches, _seed_setup
from esl_mjx.sim import seed_stack as ss, training as sim_training
from esl_mjx.sim.data_parallel import make_mesh
from esl_mjx.sim.point_writer import PointWriter
runs = [_seed_setup(s) for s in SEEDS]
env = PointWriter()
setup = sim_training.SimSetup(runs[0][1], env, runs[0][3], 2, True)
params = ss.stack([{"fixed": r[2]["fixed"], "norm": r[2]["norm"]} for r in runs])
programs = ss.SeedPrograms()
out = []
for mesh in (make_mesh(jax.devices()[:1]), make_mesh()):
    state = ss.replicate_seeds(ss.stack([r[4] for r in runs]), mesh)
    batch = ss.shard_seeds(ss.stack(_batches(runs[0][0], 0)), mesh)
    state, m = programs.train_step(state, ss.replicate_seeds(params, mesh), env.params(0.1), batch, setup=setup)
    print("shards", len(batch.start.sharding.device_set))
    out.append((np.asarray(m["loss"]), np.concatenate([np.ravel(x) for x in jax.tree.leaves(state.trainable)])))
np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-5)
np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-4, atol=1e-7)
print("same", out[0][0].tolist(), out[1][0].tolist())
"""


def test_one_device_and_four_forced_host_devices_give_the_same_step():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false",
               JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", _SHARDED, str(ROOT / "tests"), str(ROOT)], env=env, capture_output=True,
                       text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "shards 1" in r.stdout and "shards 4" in r.stdout and "same" in r.stdout, r.stdout
