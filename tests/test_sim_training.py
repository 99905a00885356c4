"""End-to-end gradients: jax.grad vs finite differences, exact masking of diverged arms, training."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from esl_mjx.data import lasa
from esl_mjx.sim import training as sim_training
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.learn.training import init_train_state, make_optimizer
from esl_mjx.data.windows import fit_normaliser
from finite_differences import directional, grad_along
from point_writer import tiny_sim_setup

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

POINTS = 97
# tiny_sim_setup's policy (seed 0)
CFG = RunConfig(model="esl", hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))


@pytest.fixture(scope="module")
def setup():
    demos, params, env, s = tiny_sim_setup()
    lf = jax.jit(sim_training.loss_fn, static_argnames="setup")
    return dict(demos=demos, params=params, env=env, setup=s, lf=lf, wp=env.params(0.1))


def _flat(tree):
    return jnp.concatenate([jnp.ravel(x) for x in jax.tree.leaves(tree)])


def _direction(tree, seed):
    """A random direction (one normal draw per leaf) in the space of ``tree``."""
    leaves, treedef = jax.tree.flatten(tree)
    ks = jax.random.split(jax.random.key(seed), len(leaves))
    return jax.tree.unflatten(treedef, [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(ks, leaves)])


def test_grad_matches_finite_differences(setup):
    s, p = setup, setup["params"]
    batch = sim_training.make_batch(s["demos"], 3, POINTS, jax.random.key(0))
    loss, g, _ = s["lf"](p["trainable"], p, s["wp"], batch, setup=s["setup"])
    v = _direction(p["trainable"], 7)
    fd = directional(lambda t: s["lf"](t, p, s["wp"], batch, setup=s["setup"])[0], p["trainable"], v, 1e-3)
    ad = grad_along(g, v)
    assert abs(ad) > 1e-2
    np.testing.assert_allclose(ad, fd, rtol=2e-2)


def test_diverged_arm_is_masked_exactly(setup):
    s, p = setup, setup["params"]
    demos = s["demos"].copy()
    demos[3] += np.array([5000.0, 0.0], np.float32)  # arm 3 starts far away: inf/NaN within 2 steps
    batch = sim_training.make_batch(demos, 4, POINTS, jax.random.key(1))
    good = jax.tree.map(lambda x: x[:3], batch)
    loss, g, m = s["lf"](p["trainable"], p, s["wp"], batch, setup=s["setup"])
    loss3, g3, m3 = s["lf"](p["trainable"], p, s["wp"], good, setup=s["setup"])
    assert int(m["diverged_arms"]) == 1 and int(m["valid_arms"]) == 3 and int(m3["diverged_arms"]) == 0
    assert bool(jnp.all(jnp.isfinite(_flat(g)))) and np.isfinite(float(loss))
    np.testing.assert_allclose(float(loss), float(loss3), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(_flat(g)), np.asarray(_flat(g3)), rtol=1e-5, atol=1e-8)
    # Without the mask the same arm poisons everything: the per-arm gradient really is NaN.
    per_arm = jax.vmap(jax.grad(lambda t, k, st, d: sim_training.arm_loss(t, p, s["wp"], k, st, d, s["setup"])[0]),
                       in_axes=(None, 0, 0, 0))
    raw = per_arm(p["trainable"], batch.key, batch.start, batch.demo)
    assert not bool(jnp.all(jnp.isfinite(_flat(jax.tree.map(lambda x: x[3], raw)))))


def test_off_board_arm_is_trained_on_and_counted(setup):
    """An arm flagged unreachable keeps its finite trace in the loss (masking it rewarded losing arms)."""
    s, p = setup, setup["params"]
    demos = s["demos"].copy()
    demos[3] += np.array([0.0, 5000.0], np.float32)  # the point writer flags this start unreachable, stays finite
    batch = sim_training.make_batch(demos, 4, POINTS, jax.random.key(1))
    loss, g, m = s["lf"](p["trainable"], p, s["wp"], batch, setup=s["setup"])
    assert int(m["unreachable_arms"]) == 1 and int(m["diverged_arms"]) == 0 and int(m["valid_arms"]) == 4
    per_arm = jax.vmap(lambda k, st, d: sim_training.arm_loss(p["trainable"], p, s["wp"], k, st, d, s["setup"]),
                       in_axes=(0, 0, 0))
    losses, (drawn, off) = per_arm(batch.key, batch.start, batch.demo)
    assert drawn.tolist() == [True] * 4 and off.tolist() == [False, False, False, True]
    np.testing.assert_allclose(float(loss), float(jnp.mean(losses)), rtol=1e-6)
    assert float(losses[3]) > 10 * float(jnp.max(losses[:3]))  # and it is the arm that dominates the loss


def test_remat_gives_the_same_gradient(setup):
    s, p = setup, setup["params"]
    batch = sim_training.make_batch(s["demos"], 2, POINTS, jax.random.key(2))
    g1 = s["lf"](p["trainable"], p, s["wp"], batch, setup=s["setup"])[1]
    g0 = s["lf"](p["trainable"], p, s["wp"], batch, setup=s["setup"]._replace(remat=False))[1]
    np.testing.assert_allclose(np.asarray(_flat(g1)), np.asarray(_flat(g0)), rtol=1e-4, atol=1e-7)


def test_training_lowers_the_loss_and_leaves_the_reservoir_alone(setup):
    s, p = setup, setup["params"]
    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(3e-3, weight_decay=1e-4))
    st = s["setup"]._replace(tx=tx)
    state = init_train_state(CFG, p["trainable"], tx, sim_training.NOISE_STREAM)
    batch = sim_training.make_batch(s["demos"], 4, POINTS, jax.random.key(3))
    step = jax.jit(sim_training.train_step, static_argnames="setup")
    losses = []
    for _ in range(8):
        state, m = step(state, p, s["wp"], batch, setup=st)
        losses.append(float(m["loss"]))
    assert losses[-1] < 0.7 * losses[0], losses
    assert int(state.step) == 8
    assert jax.tree.structure(state.trainable) == jax.tree.structure(p["trainable"])


@pytest.mark.slow
def test_mjx_grad_matches_finite_differences():
    """Through MJX + IK + reservoir (tiny ESL, one query of 48 control steps): ~8 min to compile here."""
    from esl_mjx.sim import writer

    demos = lasa.load("S").pos.astype(np.float32)
    cfg = RunConfig(model="esl", hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    env = writer.get_writer(writer.default_config())
    st = sim_training.SimSetup(policy, env, make_optimizer(cfg), 1, True)
    wp = env.params(qpos_noise=0.002)
    batch = sim_training.make_batch(demos, 2, 49, jax.random.key(0))
    vg = jax.jit(lambda t: sim_training.loss_fn(t, params, wp, batch, st)[:2])
    loss, g = vg(params["trainable"])
    v = _direction(params["trainable"], 7)
    fd, ad = directional(lambda t: vg(t)[0], params["trainable"], v, 3e-3), grad_along(g, v)
    assert abs(ad) > 1e-3 and np.all(np.isfinite(np.asarray(_flat(g))))
    np.testing.assert_allclose(ad, fd, rtol=5e-2)


def test_sim_train_step_does_not_recompile(setup):
    # jit(train_step) over the point writer: new batches (keys, starts, demos) and a new state
    # each step must reuse the first compile (SimSetup is a hashable static argument).
    from compile_log import compile_log
    s, p = setup, setup["params"]
    state = init_train_state(CFG, p["trainable"], s["setup"].tx, sim_training.NOISE_STREAM)
    step = jax.jit(sim_training.train_step, static_argnames="setup")
    shared = {"fixed": p["fixed"], "norm": p["norm"]}
    state, _ = step(state, shared, s["wp"], sim_training.make_batch(s["demos"], 3, POINTS, jax.random.key(0)),
                    setup=s["setup"])
    cached = step._cache_size()  # jit caches are shared per function: other tests may have added entries
    with compile_log() as compiles:
        for i in range(1, 3):
            batch = sim_training.make_batch(s["demos"], 3, POINTS, jax.random.key(i))
            state, m = step(state, shared, s["wp"], batch, setup=s["setup"])
        jax.block_until_ready(m["loss"])
    assert compiles == [] and step._cache_size() == cached
    assert int(state.step) == 3


def test_train_only_moves_the_named_module_and_freezes_the_rest(setup):
    from esl_mjx.errors import InvalidConfigError
    from esl_mjx.learn.training import train_only

    s, p = setup, setup["params"]
    base = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(3e-3, weight_decay=1e-4))
    tx = train_only(base, p["trainable"], ("embed",))
    st = s["setup"]._replace(tx=tx)
    state = init_train_state(CFG, p["trainable"], tx, sim_training.NOISE_STREAM)
    batch = sim_training.make_batch(s["demos"], 4, POINTS, jax.random.key(3))
    step = jax.jit(sim_training.train_step, static_argnames="setup")
    for _ in range(3):
        state, _ = step(state, p, s["wp"], batch, setup=st)
    moved = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), state.trainable, p["trainable"])
    assert max(jax.tree.leaves(moved["embed"])) > 1e-4
    assert max(jax.tree.leaves(moved["readout"])) == 0.0  # no update, no weight decay
    # The trained half follows the unmasked optimiser on its own leaves exactly (clipping over them alone).
    grads = sim_training.loss_fn(p["trainable"], p, s["wp"], batch, s["setup"])[1]
    u_masked, _ = tx.update(grads, tx.init(p["trainable"]), p["trainable"])
    u_embed, _ = base.update(grads["embed"], base.init(p["trainable"]["embed"]), p["trainable"]["embed"])
    np.testing.assert_allclose(np.asarray(_flat(u_masked["embed"])), np.asarray(_flat(u_embed)), rtol=1e-6)
    with pytest.raises(InvalidConfigError, match="'embedding'.*valid: embed, readout"):
        train_only(base, p["trainable"], ("embedding",))


def test_burn_in_is_the_policy_fed_the_demo_for_n_queries(setup):
    from esl_mjx.sim.closed_loop import burn_in

    s, p = setup, setup["params"]
    policy = s["setup"].policy
    inputs = jnp.asarray(s["demos"][0, : 5 * policy.stride : policy.stride])  # (5, 2)
    fn = jax.jit(lambda n: burn_in(policy, p, inputs, n))
    carry = policy.init_carry(p, ())
    for n in range(6):  # the Python loop of n policy steps, vs one compiled scan with n traced
        got = fn(jnp.asarray(n, jnp.int32))
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(carry)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
        if n < 5:
            carry, _ = policy.policy_step(p, carry, inputs[n])
    assert float(jnp.abs(jax.tree.leaves(carry)[0]).sum()) > 0


def test_segment_batches_cover_the_drawing_and_their_gradient_matches_fd(setup):
    s, p = setup, setup["params"]
    stride = s["setup"].policy.stride
    batch = sim_training.make_batch(s["demos"], 14, POINTS, jax.random.key(4), segment_stride=stride)
    n = np.asarray(batch.n_burn)
    last = (s["demos"].shape[1] - POINTS) // stride
    assert batch.burn_in.shape == (14, last, 2) and n.min() >= 0 and n.max() <= last and len(set(n)) > 3
    for i in range(14):
        o = n[i] * stride
        np.testing.assert_array_equal(np.asarray(batch.demo[i]), s["demos"][i % 7, o:o + POINTS])
        np.testing.assert_array_equal(np.asarray(batch.start[i]), s["demos"][i % 7, o])
        np.testing.assert_array_equal(np.asarray(batch.burn_in[i, : n[i]]), s["demos"][i % 7, :o:stride])
    # Same noise keys as the unsegmented batch: only where the arms start differs.
    plain = sim_training.make_batch(s["demos"], 14, POINTS, jax.random.key(4))
    np.testing.assert_array_equal(np.asarray(plain.key), np.asarray(batch.key))
    assert plain.burn_in.shape == (14, 0, 2)
    # BPTT through the segment and the burn-in: jax.grad vs central differences.
    small = jax.tree.map(lambda x: x[:3], batch)
    _, g, _ = s["lf"](p["trainable"], p, s["wp"], small, setup=s["setup"])
    v = _direction(p["trainable"], 8)
    fd = directional(lambda t: s["lf"](t, p, s["wp"], small, setup=s["setup"])[0], p["trainable"], v, 1e-3)
    ad = grad_along(g, v)
    assert abs(ad) > 1e-2
    np.testing.assert_allclose(ad, fd, rtol=2e-2)
    with pytest.raises(InvalidConfigError, match="segment_stride"):
        sim_training.make_batch(s["demos"], 2, POINTS, jax.random.key(0), segment_stride=0)


def test_the_sim_trains_the_one_train_state_type(setup):
    """The sim's train step takes and returns esl_mjx.learn.training.TrainState (checkpointed as the LASA
    pipeline's is); its arm-noise key is fold_in(key(seed), 6), the LASA input noise's fold_in(key(seed), 1)."""
    from esl_mjx.learn.training import TrainState

    s, p = setup, setup["params"]
    state = init_train_state(CFG, p["trainable"], s["setup"].tx, sim_training.NOISE_STREAM)
    np.testing.assert_array_equal(state.key, jax.random.key_data(jax.random.fold_in(jax.random.key(0), 6)))
    lasa = init_train_state(CFG, p["trainable"])
    np.testing.assert_array_equal(lasa.key, jax.random.key_data(jax.random.fold_in(jax.random.key(0), 1)))
    assert jax.tree.structure(lasa.opt_state) == jax.tree.structure(state.opt_state)  # both make_optimizer(CFG)
    batch = sim_training.make_batch(s["demos"], 2, POINTS, jax.random.key(5))
    out, _ = jax.jit(sim_training.train_step, static_argnames="setup")(state, p, s["wp"], batch, setup=s["setup"])
    assert type(out) is TrainState and int(out.step) == 1
    np.testing.assert_array_equal(out.key, state.key)  # the step's keys derive from it and the step index


def test_per_module_rates_scale_each_modules_update_by_its_factor():
    """sim_optimizer with lr_scale readout=0.25: the readout's update is exactly a quarter of the unscaled
    optimiser's, f_θ's unchanged (AdamW's update is linear in its rate, decay included)."""
    from esl_mjx.sim.config import SimConfig
    from esl_mjx.sim.pipeline import sim_optimizer

    params = {"embed": {"w": jnp.ones((3, 2))}, "readout": {"w": jnp.full((2, 4), 0.5)}}
    grads = jax.tree.map(lambda p: jnp.arange(p.size, dtype=jnp.float32).reshape(p.shape) - 1.0, params)
    base = SimConfig(run=RunConfig(seed=0), steps=10)
    scaled = dataclasses.replace(base, lr_scale=("readout=0.25",))
    ups = []
    for cfg in (base, scaled):
        tx = sim_optimizer(cfg, params)
        state = tx.init(params)
        for _ in range(3):  # past the first step, where Adam's update is sign(g) x lr
            u, state = tx.update(grads, state, params)
        ups.append(u)
    np.testing.assert_allclose(np.asarray(ups[1]["readout"]["w"]), 0.25 * np.asarray(ups[0]["readout"]["w"]), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(ups[1]["embed"]["w"]), np.asarray(ups[0]["embed"]["w"]))
    assert float(jnp.abs(ups[0]["readout"]["w"]).max()) > 0
    assert optax.global_norm(ups[1]) < optax.global_norm(ups[0])


@pytest.mark.parametrize("entry,why", [("readout", "not module=factor"), ("readout=-1", "finite and > 0"),
                                       ("embed=x", "not module=factor"), ("lstm=2", "not a trained module")])
def test_bad_per_module_rates_are_refused(entry, why):
    from esl_mjx.sim.config import SimConfig

    with pytest.raises(InvalidConfigError, match=why):
        SimConfig(run=RunConfig(seed=0), lr_scale=(entry,))
