"""Drive a suite task with a trained policy: closed loop on the *observed* pen, mink IK, CPU.

At every query the model gets the pen position the task observes (the simulated pen tip
on the board, joint noise included), predicts a chunk (48, 2) in LASA units, and the
first ``policy.stride`` waypoints are executed one per 10 ms control step through the
task's pen action space (mink IK inside the task); then it is queried again. The
episode is as long as the model's own closed-loop drawing (``1 + Q * stride`` points).
:func:`evaluate_run` is the whole command ``python -m eval.policy``.
"""

from __future__ import annotations

import os
import pathlib
import time
from typing import Any, NamedTuple

import numpy as np

from esl_mjx.errors import CheckpointMissingError, InvalidConfigError
from tasks import load, resolve_task
from tasks.panda_write import CONTROL_TIMESTEP

__all__ = ["DEMO_POINTS", "Episode", "LoadedPolicy", "load_run", "episode_steps", "drive", "score", "evaluate",
           "evaluate_run"]

DEMO_POINTS = 1000  # every LASA demonstration


class LoadedPolicy(NamedTuple):
    """A policy and its parameters, as :func:`esl_mjx.learn.run_dir.load_policy` returns them."""

    policy: Any  # esl_mjx.models.policy.Policy
    params: Any  # its parameter pytree
    name: str  # model name ("esl", "esn", "ff", "ff_ens")


class Episode(NamedTuple):
    """One drawing on the simulated arm."""

    qpos: np.ndarray  # (T + 1, 7) joint positions, reset pose first
    pen: np.ndarray  # (T + 1, 2) observed pen positions, LASA units
    waypoints: np.ndarray  # (T, 2) commanded waypoints, LASA units
    rewards: np.ndarray  # (T,) task rewards in [0, 1]
    reference: np.ndarray  # (1000, 2) the episode's demonstration
    queries: int  # policy queries made
    query_ms: np.ndarray  # (queries,) wall time of each query (the first one compiles)


def load_run(run_dir: str | pathlib.Path) -> LoadedPolicy:
    """Loads the checkpoint of a training run directory; typed error if there is none.

    Checked before any compute or rendering: the folder must exist and hold a run.
    """
    path = pathlib.Path(run_dir)
    if not path.is_dir():
        raise CheckpointMissingError(f"run directory {str(path)!r} does not exist")
    from esl_mjx.learn.run_dir import load_policy  # typed errors of its own (RunFileError for a damaged config.json)

    policy, params, cfg = load_policy(path)
    return LoadedPolicy(policy, params, cfg.model)


def episode_steps(stride: int, points: int = DEMO_POINTS) -> int:
    """Control steps of a closed-loop drawing of at least ``points`` points (start included)."""
    if stride < 1:
        raise InvalidConfigError(f"policy stride must be >= 1, got {stride!r}")
    return -(-(points - 1) // stride) * stride


def drive(env, policy, params) -> Episode:
    """Runs one episode of ``env`` (pen action space) under ``policy``; see the module docstring."""
    import jax
    import jax.numpy as jnp

    if env.action_spec().shape != (2,):
        raise InvalidConfigError("the policy runner needs the pen action space (task_kwargs action_space='pen')")
    step = jax.jit(policy.policy_step)
    ts = env.reset()
    carry = policy.init_carry(params, ())
    qpos, pen = [ts.observation["joint_positions"]], [ts.observation["pen_position"]]
    waypoints, rewards, query_ms = [], [], []
    while not ts.last():
        t0 = time.perf_counter()
        carry, chunk = step(params, carry, jnp.asarray(ts.observation["pen_position"], jnp.float32))
        chunk = np.asarray(chunk, dtype=np.float64)[: policy.stride]  # (stride, 2)
        query_ms.append(1e3 * (time.perf_counter() - t0))
        for waypoint in chunk:
            ts = env.step(waypoint)
            qpos.append(ts.observation["joint_positions"])
            pen.append(ts.observation["pen_position"])
            waypoints.append(waypoint)
            rewards.append(ts.reward)
            if ts.last():
                break
    return Episode(np.array(qpos), np.array(pen), np.array(waypoints), np.array(rewards),
                   np.array(env.task.reference), len(query_ms), np.array(query_ms))  # fmt: skip


def score(episode: Episode) -> dict[str, float]:
    """Fréchet and DTW (LASA units) of the pen trace against the demo, and the mean reward."""
    from esl_mjx.data import metrics

    return {
        "frechet": float(metrics.frechet(episode.pen, episode.reference)),
        "dtw": float(metrics.dtw(episode.pen, episode.reference)),
        "mean_reward": float(np.mean(episode.rewards)),
        "final_distance": float(np.linalg.norm(episode.pen[-1] - episode.reference[-1])),
    }


def evaluate(loaded: LoadedPolicy, shape: str, noise: float = 0.0, seed: int = 0, demo: int | None = 0,
             visual_meshes: bool = False) -> tuple[Episode, dict[str, Any]]:  # fmt: skip
    """Builds the task, drives it, scores it: (episode, metrics dict)."""
    steps = episode_steps(loaded.policy.stride)
    env = load("panda_write", shape, task_kwargs={
        "action_space": "pen", "joint_noise": noise, "random": seed, "demo": demo,
        "time_limit": steps * CONTROL_TIMESTEP, "visual_meshes": visual_meshes,
    })  # fmt: skip
    t0 = time.perf_counter()
    episode = drive(env, loaded.policy, loaded.params)
    result = {"model": loaded.name, "shape": env.task.shape, "joint_noise": noise, "seed": seed, "demo": demo,
              "steps": len(episode.rewards), "queries": episode.queries, "wall_seconds": time.perf_counter() - t0,
              "ms_per_query": float(np.median(episode.query_ms[1:] if episode.queries > 1 else episode.query_ms)),
              **score(episode)}  # fmt: skip
    return episode, result


def evaluate_run(run_dir: str | os.PathLike, shape: str, noise: float = 0.0, seed: int = 0, demo: int | None = 0,
                 out: str | os.PathLike | None = None) -> dict[str, Any]:  # fmt: skip
    """:func:`evaluate` of the policy of ``run_dir`` on task ``shape`` (an alias is fine); the metrics
    are also written to ``out`` (JSON, atomically) when given. Every argument is checked first."""
    if not (np.isfinite(noise) and noise >= 0):
        raise InvalidConfigError(f"--noise {noise} must be finite and >= 0")
    shape = resolve_task("panda_write", shape)
    _, result = evaluate(load_run(run_dir), shape, noise, seed, demo)
    if out:
        from esl_mjx.run.atomic_write import write_json

        write_json(out, result)
    return result
