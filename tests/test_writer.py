"""The MJX writer: MJX vs CPU MuJoCo, demo replay fidelity, noise, flags, determinism, grad."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import robots
from esl_mjx.data import lasa
from esl_mjx.sim import writer
from esl_mjx.errors import InvalidConfigError
from esl_mjx.data.metrics import frechet
from finite_differences import directional, grad_along

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

B = 4  # one batch shape for every replay below: one compile
XLA_FAST_COMPILE = {"xla_backend_optimization_level": 0}


@pytest.fixture(scope="module")
def env():
    return writer.get_writer(writer.default_config())


@pytest.fixture(scope="module")
def demos():
    return lasa.load("S").pos.astype(np.float32)  # (7, 1000, 2)


def _frechet(pen, demo):  # (B, T, 2), (T, 2) -> (B,)
    return np.asarray(jax.jit(jax.vmap(frechet, (0, None)))(jnp.asarray(pen), jnp.asarray(demo)))


def test_same_controls_same_trajectory_on_mjx_and_cpu(env):
    m = env.mj_model
    rng = np.random.default_rng(0)
    n_ctrl, sub = 60, env.config.substeps
    ctrls = robots.HOME_QPOS + np.cumsum(rng.normal(0, 0.01, (n_ctrl, 7)), 0)  # (60, 7) smooth walk
    d = mujoco.MjData(m)
    d.qpos[:] = robots.HOME_QPOS
    cpu = []
    for u in ctrls:
        d.ctrl[:] = u
        for _ in range(sub):
            mujoco.mj_step(m, d)
        cpu.append(d.qpos.copy())

    @jax.jit
    def run(mx, ctrls):
        d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(robots.HOME_QPOS, jnp.float32))

        def ctrl_step(d, u):
            d, _ = jax.lax.scan(lambda d, _: (mjx.step(mx, d.replace(ctrl=u)), None), d, None, length=sub)
            return d, d.qpos

        return jax.lax.scan(ctrl_step, d0, ctrls)[1]

    ours = np.asarray(run(mjx.put_model(m), jnp.asarray(ctrls, jnp.float32)))
    assert np.abs(np.asarray(cpu) - robots.HOME_QPOS).max() > 0.05  # it really moved
    np.testing.assert_allclose(ours, np.asarray(cpu), atol=1e-4)


@pytest.fixture(scope="module")
def clean(env, demos):
    """sigma = 0: two demos as they are, one with a NaN waypoint, one with an off-board one."""
    wps = np.stack([demos[0], demos[1], demos[0].copy(), demos[0].copy()])  # (B, T, 2)
    wps[2, 500] = np.nan
    wps[3, 300] = [0.0, 90.0]  # 0.72 m forward: off the board
    tr = env.replay(env.params(), jax.random.split(jax.random.key(0), B), jnp.asarray(wps))
    return wps, jax.tree.map(np.asarray, tr)


def test_replaying_a_demo_reproduces_it(clean, demos):
    _, tr = clean
    fr = _frechet(tr.pen[:2], demos[0]), _frechet(tr.pen[1:2], demos[1])
    assert fr[0][0] < 0.5 and fr[1][0] < 0.5, fr
    assert not tr.unreachable[:2].any() and not tr.invalid_waypoint[:2].any()
    assert tr.ik_error[:2].max() < 1e-3
    assert tr.pen.shape == (B, 1000, 2) and tr.qpos.shape == (B, 1000, 7)


def test_the_pen_is_where_it_was_asked_when_it_was_asked(clean, env):
    """Fréchet ignores time, so the replay above would pass with a pen several waypoints late; a closed
    loop fed the pen would not (tests/test_sim_baselines.py). After step t the pen is at waypoint t,
    not at an earlier one: without the servos' velocity feedforward (``velocity_feedforward=False``)
    it trails by 5 steps (0.75 units pointwise on demo 0, 0.06 at that lag)."""
    wps, tr = clean
    for i in (0, 1):
        err = [np.linalg.norm(tr.pen[i, k:] - wps[i, : len(wps[i]) - k], axis=-1).mean() for k in range(10)]
        assert int(np.argmin(err)) == 0 and err[0] < 0.2, err
    lag = np.asarray(writer.servo_lag(env.params().model))  # (kv + damping) / kp of Menagerie's Panda
    np.testing.assert_allclose(lag, [60 / 1000] * 2 + [44 / 750] * 2 + [4 / 300] * 3, rtol=1e-5)


def test_bad_waypoints_are_flagged_never_nan(clean, demos):
    _, tr = clean
    assert np.all(np.isfinite(tr.pen)) and np.all(np.isfinite(tr.qpos))
    assert tr.invalid_waypoint[2].nonzero()[0].tolist() == [500]
    assert not tr.unreachable[2].any()
    assert 300 in tr.unreachable[3].nonzero()[0].tolist()
    assert _frechet(tr.pen[2:3], demos[0])[0] < 0.5  # the held target is harmless


@pytest.fixture(scope="module")
def noisy(env, demos):
    wps = jnp.asarray(np.broadcast_to(demos[0], (B,) + demos[0].shape))
    keys = jax.random.split(jax.random.key(1), B)
    out = {}
    for sigma in (0.0, 0.005, 0.01, 0.02):
        out[sigma] = np.asarray(env.replay(env.params(qpos_noise=sigma), keys, wps).pen)
    out["again"] = np.asarray(env.replay(env.params(qpos_noise=0.01), keys, wps).pen)
    return out


def test_degradation_is_monotone_in_sigma(noisy, demos):
    means = [_frechet(noisy[s], demos[0]).mean() for s in (0.0, 0.005, 0.01, 0.02)]
    assert all(a < b for a, b in zip(means, means[1:])), means
    assert means[0] < 0.5 < means[-1]


def test_noise_is_seeded(noisy):
    np.testing.assert_array_equal(noisy[0.01], noisy["again"])  # same keys, same trace
    assert np.abs(noisy[0.01][0] - noisy[0.01][1]).max() > 1e-3  # arms draw their own noise


def test_ctrl_noise_perturbs_independently(env, demos):
    p = env.params(qpos_noise=0.0, ctrl_noise=0.02)
    assert float(p.noise.qpos_sigma) == 0.0 and float(p.noise.ctrl_sigma) == pytest.approx(0.02)
    with pytest.raises(InvalidConfigError, match="-0.1"):
        env.params(qpos_noise=-0.1)


def test_unrolled_control_step_equals_the_looped_one(demos):
    # WriterConfig.unroll writes the IK iterations and substeps as straight-line code: same numbers.
    # Two substeps of 2 ms (not five) and 2 IK iterations: the same loops to unroll, a smaller program.
    # Each program is lowered and compiled once, both alike and without XLA's backend (LLVM)
    # optimisations, a fraction of the compile time: the comparison is between the two programs.
    env, flat = (writer.get_writer(writer.default_config(ctrl_dt=0.004, unroll=u)) for u in (False, True))
    assert env.config.substeps == 2 and env.config.ik_iterations == 2
    params = env.params(qpos_noise=0.01)
    wps = jnp.asarray(demos[0, :6])
    s0 = jax.jit(env.reset).lower(params, jax.random.key(2), wps[0]).compile(XLA_FAST_COMPILE)(
        params, jax.random.key(2), wps[0])
    lowered = {w: jax.jit(w.step).lower(params, s0, wps[1]) for w in (env, flat)}
    loops = {w: lowered[w].as_text().count("stablehlo.while") for w in (env, flat)}
    assert loops[flat] < loops[env], loops
    steps = {w: lowered[w].compile(XLA_FAST_COMPILE) for w in (env, flat)}
    a = b = s0
    for wp in wps[1:]:
        a, b = steps[env](params, a, wp), steps[flat](params, b, wp)
    np.testing.assert_allclose(b.data.qpos, a.data.qpos, atol=1e-6)
    np.testing.assert_allclose(b.pen, a.pen, rtol=1e-5)  # float32 rounding of ~40-unit values
    assert np.abs(np.asarray(a.data.qpos - s0.data.qpos)).max() > 1e-3  # it moved


def test_substeps_equal_a_python_loop_over_data_values_and_gradients(demos):
    # Writer._substeps carries (qpos, qvel, act, time, qacc_warmstart) through its loop, the last step
    # outside it, its body a jax.checkpoint (remat_substeps): against physics.step called substeps times
    # in Python on the whole Data, the same state after them and the same gradient of the pen height
    # with respect to the joints before them, with and without the checkpoint.
    from esl_mjx.sim import physics

    envs = [writer.get_writer(writer.default_config(ctrl_dt=0.006, remat_substeps=r)) for r in (True, False)]
    env = envs[0]
    assert env.config.substeps == 3
    params = env.params(qpos_noise=0.0)
    m = params.model
    s0 = jax.jit(env.reset).lower(params, jax.random.key(4), jnp.asarray(demos[0, 0])).compile(XLA_FAST_COMPILE)(
        params, jax.random.key(4), jnp.asarray(demos[0, 0]))
    d0 = s0.data.replace(qvel=s0.data.qvel + 0.3, ctrl=s0.data.qpos + 0.05)  # moving, and pulled somewhere

    def loop(q):
        d = d0.replace(qpos=q)
        for _ in range(3):
            d = physics.step(m, d)
        return d

    def height(run):
        return lambda q: jnp.sum(run(q).qpos ** 2) + jnp.sum(run(q).xpos[:, 2])

    ref = jax.jit(loop).lower(d0.qpos).compile(XLA_FAST_COMPILE)(d0.qpos)
    g_ref = jax.jit(jax.grad(height(loop))).lower(d0.qpos).compile(XLA_FAST_COMPILE)(d0.qpos)
    for e in envs:
        run = lambda q, e=e: e._substeps(m, d0.replace(qpos=q))
        got = jax.jit(run).lower(d0.qpos).compile(XLA_FAST_COMPILE)(d0.qpos)
        for f in ("qpos", "qvel", "xpos", "qacc"):
            np.testing.assert_allclose(getattr(got, f), getattr(ref, f), rtol=1e-5, atol=1e-6, err_msg=f)
        g = jax.jit(jax.grad(height(run))).lower(d0.qpos).compile(XLA_FAST_COMPILE)(d0.qpos)
        np.testing.assert_allclose(g, g_ref, rtol=1e-4, atol=1e-5)
    assert np.abs(np.asarray(ref.qpos - d0.qpos)).max() > 1e-4 and np.abs(np.asarray(g_ref)).max() > 1e-3


def test_straight_line_physics_draws_what_mjx_step_draws(demos):
    # The default writer's physics (esl_mjx.sim.physics.step) against mjx.step itself (mjx_step=True), on
    # the same arm and waypoints with joint noise: the same pen and joints to float32 rounding.
    env, ref = (writer.get_writer(writer.default_config(ctrl_dt=0.004, mjx_step=r)) for r in (False, True))
    params = env.params(qpos_noise=0.01)
    wps = jnp.asarray(demos[0, :6])
    s0 = jax.jit(env.reset).lower(params, jax.random.key(3), wps[0]).compile(XLA_FAST_COMPILE)(
        params, jax.random.key(3), wps[0])
    steps = {w: jax.jit(w.step).lower(params, s0, wps[1]).compile(XLA_FAST_COMPILE) for w in (env, ref)}
    a = b = s0
    for wp in wps[1:]:
        a, b = steps[env](params, a, wp), steps[ref](params, b, wp)
    np.testing.assert_allclose(a.data.qpos, b.data.qpos, atol=1e-6)
    np.testing.assert_allclose(a.pen, b.pen, rtol=1e-5)
    assert np.abs(np.asarray(a.data.qpos - s0.data.qpos)).max() > 1e-3  # it moved


def test_invalid_config():
    with pytest.raises(InvalidConfigError, match="multiple"):
        writer.default_config(ctrl_dt=0.003)
    with pytest.raises(InvalidConfigError, match="ik_iterations"):
        writer.default_config(ik_iterations=0)


@pytest.mark.slow
def test_grad_through_rollout_matches_finite_differences(env, demos):
    """Reverse mode through reset + scan(step) (IK + noise + physics); ~2-3 min to compile."""
    p = env.params(qpos_noise=0.001)
    wps = jnp.asarray(demos[0][:6])
    s0 = jax.jit(env.reset)(p, jax.random.key(0), wps[0])

    def loss(w):
        _, tr = env.rollout(p, s0, w)
        return jnp.sum(tr.pen[-1] * jnp.array([1.0, -0.5])) + jnp.sum(tr.pen[2])

    vg = jax.jit(jax.value_and_grad(loss))
    g = np.asarray(vg(wps)[1])
    v = jnp.asarray(np.random.default_rng(0).normal(size=wps.shape).astype(np.float32))
    fd = directional(lambda w: vg(w)[0], wps, v, 0.05)
    assert np.all(np.isfinite(g)) and np.abs(g).max() > 1e-3
    np.testing.assert_allclose(grad_along(g, v), fd, rtol=5e-2)
