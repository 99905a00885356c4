"""The panda_write suite, dm_control ``suite_test.py`` style: every task, both action spaces."""

import math

import numpy as np
import pytest
from dm_control.utils import rewards

import tasks
from esl_mjx.data import lasa
from esl_mjx.errors import InvalidActionError, InvalidConfigError, UnknownDomainError, UnknownTaskError

STEPS = 5  # control steps per test episode (time_limit = 0.05 s)


def _env(shape="Sshape", **kw):
    kwargs = {"random": 0, "time_limit": STEPS * 0.01, "visual_meshes": False, **kw}
    return tasks.load("panda_write", shape, task_kwargs=kwargs)


def _rollout(env, seed):
    """Runs one episode with uniform random actions from the spec: (observations, rewards, last ts)."""
    rng = np.random.default_rng(seed)
    spec = env.action_spec()
    ts = env.reset()
    obs, rew = [ts.observation], []
    while not ts.last():
        ts = env.step(rng.uniform(spec.minimum, spec.maximum))
        obs.append(ts.observation)
        rew.append(ts.reward)
    return obs, rew, ts


def test_registry_lists_every_shape_and_tag():
    assert tasks.ALL_TASKS == tuple(("panda_write", s) for s in lasa.SHAPES)
    assert len(tasks.tagged("paper")) == 10 and len(tasks.tagged("multi_model")) == 4
    assert len(tasks.tagged("single_stroke")) == 26
    assert {t for _, t in tasks.tagged("paper")} == set(lasa.PAPER_SHAPES)


@pytest.mark.parametrize("domain,task", tasks.ALL_TASKS)
def test_task_contract(domain, task):
    """reset/step work, observations match the spec, reward in [0, 1], no NaN, terminates."""
    space = "pen" if lasa.SHAPES.index(task) % 2 else "joint"
    env = tasks.load(domain, task, task_kwargs={"random": 3, "time_limit": 0.05, "visual_meshes": False,
                                                "action_space": space, "joint_noise": 0.01})
    spec = env.observation_spec()
    obs, rew, last = _rollout(env, seed=1)
    assert len(rew) == STEPS and last.discount == 1.0
    for o in obs:
        assert list(o) == list(spec)
        for name, value in o.items():
            spec[name].validate(value)  # shape and dtype
            assert np.all(np.isfinite(value)), name
    assert all(0.0 <= r <= 1.0 for r in rew)
    # The episode starts with the pen on the reference's first point, at rest.
    np.testing.assert_allclose(obs[0]["pen_position"], env.task.reference[0], atol=0.01)
    assert abs(obs[0]["pen_height"][0]) < 1e-4
    np.testing.assert_allclose(obs[0]["progress"], [0.0])
    np.testing.assert_allclose(obs[-1]["progress"], [1.0])


@pytest.mark.parametrize("space", ["joint", "pen"])
def test_same_seed_same_rollout_other_seed_differs(space):
    a, b, c = (_env(random=s, joint_noise=0.02, action_space=space) for s in (7, 7, 8))
    oa, ra, _ = _rollout(a, seed=0)
    ob, rb, _ = _rollout(b, seed=0)
    oc, _, _ = _rollout(c, seed=0)
    assert ra == rb
    for x, y in zip(oa, ob):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert not np.array_equal(oa[-1]["joint_positions"], oc[-1]["joint_positions"])


def test_pen_actions_trace_the_demo():
    """Feeding the reference itself as pen waypoints keeps the pen on the path (reward 1)."""
    env = _env(action_space="pen", demo=2, time_limit=1.0)
    ts = env.reset()
    ref = env.task.reference
    np.testing.assert_array_equal(ref, lasa.load("S").pos[2])
    pens, rews = [], []
    while not ts.last():
        ts = env.step(ts.observation["reference"][0])  # the next waypoint
        pens.append(ts.observation["pen_position"])
        rews.append(ts.reward)
    lag = np.linalg.norm(np.array(pens) - ref[1:101], axis=-1)
    assert len(pens) == 100 and min(rews) > 0.99
    assert lag.max() < 2.0, lag.max()  # LASA units; the servos trail by ~1 point at most


def test_reward_matches_its_definition_off_the_path():
    """Joint targets that swing the arm away: reward equals the two Gaussian tolerances."""
    env = _env(time_limit=0.5)
    ts = env.reset()
    target = ts.observation["joint_positions"] + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    while not ts.last():
        ts = env.step(target)
    d = np.min(np.linalg.norm(env.task.reference - ts.observation["pen_position"], axis=-1))
    h = ts.observation["pen_height"][0]

    def gauss(x, bound, margin):  # dm_control's gaussian sigmoid, 0.1 at the margin
        x = max(abs(x) - bound, 0.0) / margin
        return math.exp(-0.5 * (x * math.sqrt(-2 * math.log(0.1))) ** 2)

    assert d > 10.0  # 0.3 rad on the base joint is ~0.14 m = ~45 units
    assert ts.reward == pytest.approx(gauss(d, 0.5, 5.0) * gauss(h, 0.002, 0.01), rel=1e-6)
    assert ts.reward < 1e-3
    assert rewards.tolerance(0.0, bounds=(0, 0.5), margin=5.0) == 1.0


def test_out_of_bounds_action_is_clipped():
    a, b = _env(), _env()
    a.reset(), b.reset()
    hi = a.action_spec().maximum
    ta = a.step(hi + 100.0)
    tb = b.step(hi)
    np.testing.assert_array_equal(ta.observation["joint_positions"], tb.observation["joint_positions"])


@pytest.mark.parametrize("action", [np.zeros(6), np.full(7, np.nan), [[0.0] * 7]])
def test_bad_action_raises(action):
    env = _env()
    env.reset()
    with pytest.raises(InvalidActionError, match="joint_targets"):
        env.step(action)


def test_bad_names_and_kwargs_list_valid_values():
    with pytest.raises(UnknownDomainError, match="panda_write"):
        tasks.load("cheetah", "S")
    with pytest.raises(UnknownTaskError, match="Sshape"):
        tasks.load("panda_write", "Omega")
    with pytest.raises(UnknownTaskError, match="single_stroke"):
        tasks.tagged("nope")
    with pytest.raises(InvalidConfigError, match="action_space"):
        _env(speed=2)
    with pytest.raises(InvalidConfigError, match="'torque'"):
        _env(action_space="torque")
    with pytest.raises(InvalidConfigError, match="demo=7"):
        _env(demo=7)


def test_aliases_and_environment_kwargs():
    env = tasks.load("panda_write", "multi_models_1", task_kwargs={"visual_meshes": False, "random": 0},
                     environment_kwargs={"flat_observation": True})
    assert env.task.shape == "Multi_Models_1" and env.task.n_steps == 999
    ts = env.reset()
    assert ts.observation["observations"].shape == (7 + 7 + 2 + 1 + 16 + 1,)
    assert env.control_timestep() == pytest.approx(0.01)
