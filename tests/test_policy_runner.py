"""The policy runner (tasks.policy_runner, eval.policy): closed loop on the observed pen, one waypoint
per step, joint noise."""

import jax.numpy as jnp
import numpy as np
import pytest
import similaritymeasures

import tasks
from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.errors import CheckpointMissingError, EslMjxError, RunFileError
from esl_mjx.learn.config import ReservoirConfig, RunConfig
from esl_mjx.models.policy import Policy
from esl_mjx.learn.policies import init_policy
from esl_mjx.run.cli import run_cli
from eval import policy as policy_cli
from tasks import policy_runner as runner

DEMO = np.asarray(lasa.load("S").pos[0], np.float32)  # (1000, 2)


def _offset_policy(v, stride=48):
    """chunk[k] = observed pen + (k + 1) v: reveals exactly which position the model saw."""
    ks = jnp.arange(1, 49, dtype=jnp.float32)[:, None]
    return Policy("offset", lambda p, b: (), lambda p, c, pos: (c, pos[..., None, :] + ks * jnp.asarray(v)), stride)


def _replay_policy():
    """Replays the demo chunk by chunk (carry: query count), ignoring the pen position."""
    padded = jnp.asarray(np.concatenate([DEMO, np.repeat(DEMO[-1:], 60, 0)]))

    def step(params, q, pos):
        return q + 1, jnp.take(padded, 1 + 48 * q + jnp.arange(48), axis=0)

    return Policy("replay", lambda p, b: jnp.int32(0), step, 48)


def _env(noise=0.0, seed=0, steps=None, stride=48):
    steps = steps or runner.episode_steps(stride)
    return tasks.load("panda_write", "S", task_kwargs={"action_space": "pen", "demo": 0, "random": seed,
                                                        "joint_noise": noise, "time_limit": steps * 0.01,
                                                        "visual_meshes": False})  # fmt: skip


def test_episode_length_matches_the_models_drawing():
    assert runner.episode_steps(48) == 21 * 48 and runner.episode_steps(24) == 42 * 24


@pytest.mark.parametrize("stride", [48, 24])
def test_model_sees_the_observed_pen_and_waypoints_run_one_per_step(stride):
    v = np.array([0.05, -0.03], np.float32)
    ep = runner.drive(_env(steps=4 * stride), _offset_policy(v, stride), params=None)
    assert ep.queries == 4 and len(ep.waypoints) == 4 * stride and ep.qpos.shape == (4 * stride + 1, 7)
    for q in range(4):
        i = q * stride  # pen observed at the query; waypoints k = 0..stride-1 follow it
        np.testing.assert_allclose(ep.waypoints[i : i + stride] - ep.pen[i], np.outer(np.arange(1, stride + 1), v),
                                   atol=1e-4)  # fmt: skip
    assert not np.allclose(ep.pen[stride], ep.pen[0] + stride * v, atol=1e-6)  # observed, not predicted


def test_replayed_demo_is_traced_closely_and_noise_hurts():
    clean = runner.drive(_env(), _replay_policy(), None)
    score = runner.score(clean)
    assert clean.queries == 21 and len(clean.rewards) == 1008
    assert score["frechet"] < 2.0 and score["mean_reward"] > 0.98 and score["final_distance"] < 1.0, score
    noisy_a = runner.drive(_env(noise=0.02, seed=1), _replay_policy(), None)
    noisy_b = runner.drive(_env(noise=0.02, seed=1), _replay_policy(), None)
    np.testing.assert_array_equal(noisy_a.qpos, noisy_b.qpos)  # same seed, same rollout
    assert runner.score(noisy_a)["frechet"] > score["frechet"] + 1.0


def test_a_real_esl_runs_through_evaluate():
    cfg = RunConfig(model="esl", hidden=8, reservoir=ReservoirConfig(n_nodes=100))
    policy, params, _ = init_policy(cfg, fit_normaliser(lasa.load("S").pos))
    loaded = runner.LoadedPolicy(policy, params, "esl")
    ep, result = runner.evaluate(loaded, "S", noise=0.005, seed=0)
    assert result["steps"] == 1008 and result["queries"] == 21 and result["shape"] == "Sshape"
    assert np.all(np.isfinite(ep.pen)) and 0.0 <= result["mean_reward"] <= 1.0
    # the oracle, on the pen trace the episode recorded and the task's own reference demo
    np.testing.assert_array_equal(ep.reference, lasa.load("S").pos[0])
    assert result["frechet"] == pytest.approx(similaritymeasures.frechet_dist(ep.pen, ep.reference), rel=1e-5)
    assert result["final_distance"] == pytest.approx(float(np.linalg.norm(ep.pen[-1] - ep.reference[-1])))
    assert result["mean_reward"] == pytest.approx(float(np.mean(ep.rewards)))


def test_joint_action_space_is_refused():
    env = tasks.load("panda_write", "S", task_kwargs={"visual_meshes": False})
    with pytest.raises(Exception, match="pen action space"):
        runner.drive(env, _replay_policy(), None)


def test_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(CheckpointMissingError, match="does not exist"):
        runner.load_run(tmp_path / "nope")
    assert run_cli(policy_cli.main, ["--run", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: run directory") and "\n" not in err
    with pytest.raises(EslMjxError):
        runner.load_run(tmp_path)  # exists, but holds no run
    (tmp_path / "config.json").write_text('{"model": "esl", "n_no')  # cut
    with pytest.raises(RunFileError, match="config.json is not valid JSON"):
        runner.load_run(tmp_path)


def test_load_run_restores_a_saved_checkpoint(tmp_path):
    from esl_mjx.learn.run_dir import checkpoint_tree, prepare_run_dir
    from esl_mjx.run.checkpoint_store import CheckpointStore
    from esl_mjx.learn.training import init_train_state

    cfg = RunConfig(model="esl", hidden=8, seed=3, reservoir=ReservoirConfig(n_nodes=100))
    norm = fit_normaliser(lasa.load("S").pos)
    policy, params, _ = init_policy(cfg, norm)
    prepare_run_dir(tmp_path, cfg)
    store = CheckpointStore(tmp_path)
    store.save(0, checkpoint_tree(init_train_state(cfg, params["trainable"]), norm))
    store.close()
    loaded = runner.load_run(tmp_path)
    assert loaded.name == "esl" and loaded.policy.stride == 48
    start = jnp.asarray(DEMO[0])
    _, want = policy.policy_step(params, policy.init_carry(params, ()), start)
    _, got = loaded.policy.policy_step(loaded.params, loaded.policy.init_carry(loaded.params, ()), start)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


_SAVE_ON_ANOTHER_DEVICE = """
import sys, jax, jax.numpy as jnp
from esl_mjx.run.checkpoint_store import CheckpointStore
dev = jax.devices()[3]  # a device the restoring process does not have
tree = {"a": jax.device_put(jnp.arange(6.0).reshape(2, 3), dev), "b": jax.device_put(jnp.ones(4, jnp.int32), dev)}
store = CheckpointStore(sys.argv[1]); store.save(7, tree); store.close()
"""


def test_checkpoint_from_another_device_restores_here(tmp_path):
    """Saved on cpu:3 of a 4-device process (as a GPU run saves on cuda:0), restored in this
    1-device process: orbax's saved sharding names a device that is not here."""
    import os
    import subprocess
    import sys

    import jax

    from esl_mjx.run.checkpoint_store import CheckpointStore
    from esl_mjx.errors import ArchitectureMismatchError

    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", _SAVE_ON_ANOTHER_DEVICE, str(tmp_path)], env=env, check=True,
                   cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert len(jax.devices()) < 4
    store = CheckpointStore(tmp_path)
    template = {"a": jnp.zeros((2, 3)), "b": jnp.zeros(4, jnp.int32)}
    got = store.restore(template)
    np.testing.assert_array_equal(np.asarray(got["a"]), np.arange(6.0).reshape(2, 3))
    np.testing.assert_array_equal(np.asarray(got["b"]), np.ones(4, np.int32))
    head = store.restore({"a": jnp.zeros((2, 3))}, prefix=True)  # the leading leaf only
    np.testing.assert_array_equal(np.asarray(head["a"]), np.arange(6.0).reshape(2, 3))
    with pytest.raises(ArchitectureMismatchError, match=r"\(2 arrays\) does not match"):
        store.restore({"a": jnp.zeros((3, 2)), "b": jnp.zeros(4, jnp.int32)})
    with pytest.raises(ArchitectureMismatchError, match="does not match this model's 1 arrays"):
        store.restore({"a": jnp.zeros((2, 3))})
    store.close()
