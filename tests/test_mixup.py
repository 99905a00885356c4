"""Mixtures of training demos (esl_mjx.learn.training.mix_demos): windows of the mixed demos, by a loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data.windows import WINDOW, make_windows
from esl_mjx.learn.training import mix_demos


def test_mixed_windows_are_the_windows_of_mixed_demos():
    rng = np.random.default_rng(0)
    demos = jnp.asarray(rng.normal(size=(4, 300, 2)), jnp.float32)
    win = make_windows(demos, WINDOW, stride=48, n_windows=7)
    x, y = mix_demos(jax.random.key(3), win.inputs, win.targets)
    assert x.shape == (8,) + win.inputs.shape[1:] and y.shape == (8,) + win.targets.shape[1:]
    np.testing.assert_array_equal(x[:4], win.inputs)  # the demos themselves come first
    for i in range(4):  # each mixture: w demo_i + (1 - w) demo_j for one j != i and one w in [0, 1]
        found = []
        for j in range(4):
            if j == i:
                continue
            d = win.inputs[i] - win.inputs[j]
            w = float(jnp.vdot(x[4 + i] - win.inputs[j], d) / jnp.vdot(d, d))
            mixed = make_windows(w * demos[i:i + 1] + (1 - w) * demos[j:j + 1], WINDOW, stride=48, n_windows=7)
            if 0 <= w <= 1 and np.allclose(x[4 + i], mixed.inputs[0], atol=1e-5):
                np.testing.assert_allclose(y[4 + i], mixed.targets[0], atol=1e-5)
                found.append(j)
        assert len(found) == 1, (i, found)


def test_mixtures_differ_between_keys_and_never_pair_a_demo_with_itself():
    x = jnp.arange(5.0).reshape(5, 1, 1)
    a, _ = mix_demos(jax.random.key(0), x, jnp.zeros((5, 1, 1, 1)))
    b, _ = mix_demos(jax.random.key(1), x, jnp.zeros((5, 1, 1, 1)))
    assert not np.allclose(a[5:], b[5:])
    for k in range(20):  # a mixture equal to its own demo would need j == i or w == 1
        m, _ = mix_demos(jax.random.key(k), x, jnp.zeros((5, 1, 1, 1)))
        assert not np.allclose(m[5:, 0, 0], x[:, 0, 0], atol=1e-6)


@pytest.mark.parametrize("feedback", ["teacher", "rollout"])
def test_loss_without_mixup_is_unchanged_and_with_it_averages_both_halves(feedback):
    from esl_mjx.learn.config import ReadoutConfig, ReservoirConfig, RunConfig
    from esl_mjx.learn.policies import build_model
    from esl_mjx.learn.training import loss_fn
    from esl_mjx.models.policy import split_model

    cfg = RunConfig(model="esl", hidden=8, reservoir=ReservoirConfig(n_nodes=64),
                    readout=ReadoutConfig(kind="linear+mlp"))
    graphdef, trainable, fixed = split_model(build_model(cfg))
    rng = np.random.default_rng(1)
    demos = jnp.asarray(np.cumsum(rng.normal(size=(3, 200, 2)) * 0.01, axis=1), jnp.float32)
    win = make_windows(demos, WINDOW, stride=48, n_windows=4)
    key = jax.random.key(2)
    base = loss_fn(trainable, fixed, graphdef, win.inputs, win.targets, key, feedback, 0.0)
    mixed = loss_fn(trainable, fixed, graphdef, win.inputs, win.targets, key, feedback, 0.0, mixup=True)
    _, km = jax.random.split(key)
    x, y = mix_demos(km, win.inputs, win.targets)
    half = loss_fn(trainable, fixed, graphdef, x[3:], y[3:], key, feedback, 0.0)
    np.testing.assert_allclose(float(mixed), (float(base) + float(half)) / 2, rtol=1e-5)
