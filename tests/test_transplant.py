"""Start transplants (esl_mjx.data.transplant) against a Python loop, and how configs use them."""

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.transplant import transplant_starts
from esl_mjx.data.windows import WINDOW, fit_normaliser, make_windows, normalise
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import BpttConfig, DataConfig, ReadoutConfig, RunConfig
from esl_mjx.multitask.config import MultiTaskConfig


def test_transplants_against_a_loop_on_real_demos():
    pos = lasa.load("CShape").pos[:4].astype(np.float64)  # 4 demos, 1000 points
    out = transplant_starts(pos)
    assert out.shape == (16, 1000, 2)
    np.testing.assert_array_equal(out[:4], pos)
    k = 4
    for i in range(4):
        for j in range(4):
            if j == i:
                continue
            ref = np.array([pos[i, t] + (1 - t / 999) * (pos[j, 0] - pos[i, 0]) for t in range(1000)])
            np.testing.assert_allclose(out[k], ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(out[k, 0], pos[j, 0], atol=1e-12)  # starts at j's start
            np.testing.assert_allclose(out[k, -1], pos[i, -1], atol=1e-12)  # ends at i's end
            k += 1


def test_transplants_commute_with_the_normaliser_and_run_under_jax():
    pos = lasa.load("Sshape").pos[:3].astype(np.float32)
    norm = fit_normaliser(jnp.asarray(pos))
    a = transplant_starts(normalise(jnp.asarray(pos), norm))
    b = normalise(jnp.asarray(transplant_starts(pos)), norm)
    assert isinstance(a, jnp.ndarray)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=2e-5)


def test_config_windows_hold_the_transplants_of_the_demos_passed_only():
    pos = jnp.asarray(lasa.load("LShape").pos[:5].astype(np.float32))
    cfg = RunConfig(model="ff", shape="LShape", data=DataConfig(start_transplants=True))
    w = cfg.windows(pos)
    ref = make_windows(transplant_starts(pos), WINDOW, stride=cfg.data.window_stride,
                       n_windows=cfg.data.n_windows or None)
    np.testing.assert_array_equal(np.asarray(w.inputs), np.asarray(ref.inputs))
    assert w.inputs.shape[0] == 25  # an inner fold of 5 demos transplants among its own 5
    assert RunConfig(model="ff", shape="LShape").windows(pos).inputs.shape[0] == 5


def test_transplants_refused_where_they_would_leak_or_mix_shapes():
    with pytest.raises(InvalidConfigError, match="start_transplants"):
        RunConfig(model="esl", shape="Sshape", readout=ReadoutConfig(kind="linear+mlp", warm_start=True),
                  bptt=BpttConfig(objective="inner_folds"), data=DataConfig(start_transplants=True))
    with pytest.raises(InvalidConfigError, match="start_transplants"):
        MultiTaskConfig(run=RunConfig(model="esl", data=DataConfig(start_transplants=True)))
