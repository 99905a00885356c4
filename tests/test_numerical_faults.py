"""Numerical faults and determinism: reservoir checks at every entry point, clipping counted,
diverged arms masked, same seed -> same numbers across processes."""

import hashlib
import json
import math
import pathlib
import subprocess
import sys
import warnings

import numpy as np
import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.models.reservoir import EchoStatePropertyWarning, build_reservoir
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReservoirConfig, RunConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAD_LEAK = [0.0, -0.1, 1.5, math.nan]


@pytest.mark.parametrize("leak", BAD_LEAK)
def test_build_reservoir_refuses_leak_outside_0_1(leak):
    with pytest.raises(InvalidConfigError, match="alpha"):
        build_reservoir(0, 32, 0.2, leak=leak)


@pytest.mark.parametrize("leak", BAD_LEAK)
def test_multitask_config_refuses_leak_like_build_reservoir(leak):
    with pytest.raises(InvalidConfigError, match="alpha"):
        MultiTaskConfig(shapes=("S",), run=RunConfig(model="esl", reservoir=ReservoirConfig(leak=leak)))
    with pytest.raises(InvalidConfigError, match="alpha"):  # an old run directory's flat config.json
        MultiTaskConfig.from_dict({"model": "esl", "shapes": ["S"], "overrides": [["leak", leak]]})


@pytest.mark.parametrize("leak", [1.5, math.nan])
def test_run_config_refuses_leak_like_build_reservoir(leak):
    with pytest.raises(InvalidConfigError, match="alpha"):
        RunConfig(model="esl", reservoir=ReservoirConfig(leak=leak))


def test_spectral_radius_above_one_warns_at_every_entry_point():
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.data.windows import Normaliser

    for make in (lambda: build_reservoir(0, 32, 0.2, spectral_radius=1.2),
                 lambda: MultiTaskConfig(shapes=("S",), run=RunConfig(model="esl",
                                                                      reservoir=ReservoirConfig(spectral_radius=1.2))),
                 lambda: MultiTaskConfig.from_dict({"model": "esl", "shapes": ["S"],
                                                    "overrides": [["spectral_radius", 1.2]]}),
                 lambda: init_policy(RunConfig(model="esl", reservoir=ReservoirConfig(n_nodes=32, connectivity=0.2,
                                                                                      spectral_radius=1.2)),
                                     Normaliser(np.zeros(2, np.float32), np.ones((), np.float32)))):
        with pytest.warns(EchoStatePropertyWarning, match="1.2"):
            make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_reservoir(0, 32, 0.2, spectral_radius=0.9)  # below 1: silent
    with pytest.raises(InvalidConfigError, match="spectral radius"):
        build_reservoir(0, 32, 0.2, spectral_radius=0.0)


def test_sim_training_counts_clipped_steps_and_keeps_clip_norm_apart(tmp_path):
    """The sim pipeline reports how many steps the global-norm clip acted on; configs differing only in
    clip_norm do not share a compiled optimiser."""
    from esl_mjx.sim.pipeline import train_and_evaluate
    from esl_mjx.sim.point_writer import PointWriter
    from train.configs.sim import default_config

    env = PointWriter()
    small = dict(n_nodes=64, points=49, batch=4, eval_noise=(), eval_points=49, noise=0.1, steps=3)
    loose = train_and_evaluate(default_config(clip_norm=1e6, **small), tmp_path / "a", writer=env, progress=False)
    tight = train_and_evaluate(default_config(clip_norm=1e-9, **small), tmp_path / "b", writer=env, progress=False)
    assert loose["clipped_steps"] == 0 and tight["clipped_steps"] == 3
    assert loose["loss_history"][0] == pytest.approx(tight["loss_history"][0], rel=1e-6)  # same start
    assert tight["loss_history"][-1] != pytest.approx(loose["loss_history"][-1], rel=1e-7)  # other updates


def test_lasa_training_counts_clipped_steps(tmp_path):
    import jax.numpy as jnp

    from esl_mjx.learn.policies import init_policy
    from esl_mjx.learn.training import init_train_state, make_train_step
    from esl_mjx.data.windows import Normaliser

    cfg = RunConfig(model="ff", hidden=4, reservoir=ReservoirConfig(n_nodes=8),
                    optimiser=OptimiserConfig(clip_norm=1e-9))
    _, params, graphdef = init_policy(cfg, Normaliser(jnp.zeros(2), jnp.ones(())))
    out = make_train_step(graphdef, cfg)(init_train_state(cfg, params["trainable"]), params["fixed"],
                                         jnp.ones((1, 2, 2)), jnp.ones((1, 2, 48, 2)))
    assert isinstance(out[1], dict) and bool(out[1]["clipped"])
    assert float(out[1]["grad_norm"]) > 1e-9
    # and train_and_evaluate sums them into metrics.json, across a resume

    from esl_mjx.learn.pipeline import train_and_evaluate
    small = dict(model="ff", shape="Sshape", hidden=4, checkpoint_every=2, reservoir=ReservoirConfig(n_nodes=16),
                 evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1))
    tight = train_and_evaluate(RunConfig(**small, optimiser=OptimiserConfig(steps=4, clip_norm=1e-9)),
                               tmp_path / "tight", progress=False)
    loose = train_and_evaluate(RunConfig(**small, optimiser=OptimiserConfig(steps=4, clip_norm=1e9)),
                               tmp_path / "loose", progress=False)
    assert tight["clipped_steps"] == 4 and loose["clipped_steps"] == 0
    (tmp_path / "tight" / "metrics.json").unlink()
    resumed = train_and_evaluate(RunConfig(**small, optimiser=OptimiserConfig(steps=6, clip_norm=1e-9)),
                                 tmp_path / "tight", progress=False)
    assert resumed["clipped_steps"] == 6


_FINGERPRINT = r"""
import hashlib, json, sys
import numpy as np, jax
from esl_mjx.models.reservoir import build_reservoir
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.learn.policies import init_policy
from esl_mjx.data.windows import Normaliser
out = {}
for seed in map(int, sys.argv[1:]):
    r = build_reservoir(seed, 200, 0.05, spectral_radius=0.5, leak=0.75, input_scale=2.0)
    h = hashlib.sha256()
    for a in jax.tree.leaves(r):
        h.update(np.asarray(a).tobytes())
    _, params, _ = init_policy(RunConfig(model="esl", reservoir=ReservoirConfig(n_nodes=64), seed=seed),
                               Normaliser(np.zeros(2, np.float32), np.ones((), np.float32)))
    p = hashlib.sha256()
    for a in jax.tree.leaves(params["trainable"]) + jax.tree.leaves(params["fixed"]):
        p.update(np.asarray(a).tobytes())
    out[seed] = [h.hexdigest(), p.hexdigest()]
print(json.dumps(out))
"""


def test_same_seed_same_reservoir_and_params_across_processes():
    def run(*seeds):
        p = subprocess.run([sys.executable, "-c", _FINGERPRINT, *map(str, seeds)], cwd=ROOT, capture_output=True,
                           text=True, timeout=300, check=True)
        return json.loads(p.stdout.strip().splitlines()[-1])

    a, b = run(0, 1), run(1, 0)  # other order: no hidden global state
    assert a["0"] == b["0"] and a["1"] == b["1"]
    assert a["0"][0] != a["1"][0] and a["0"][1] != a["1"][1]  # different seeds differ
    ours = hashlib.sha256()  # and this process agrees
    for x in __import__("jax").tree.leaves(build_reservoir(0, 200, 0.05, spectral_radius=0.5, leak=0.75,
                                                           input_scale=2.0)):
        ours.update(np.asarray(x).tobytes())
    assert ours.hexdigest() == a["0"][0]
