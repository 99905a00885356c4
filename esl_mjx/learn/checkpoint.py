"""Run directories: the run's ``config.json``, orbax checkpoints, and :func:`load_policy`.

Layout of a run directory::

    config.json        the RunConfig (written first; a rerun with another config is refused)
    checkpoints/<step> orbax checkpoints of {"state": TrainState, "norm": Normaliser}
    metrics.json, rollouts.npz   written by the evaluation

Orbax writes each checkpoint to a temporary folder and renames it when complete, so a
crash never leaves a half checkpoint under its final name; rerunning the same command
resumes from the latest step. The fixed reservoir is not stored: it is rebuilt from the
config's seed, which is deterministic (tested).
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

import jax.numpy as jnp

from esl_mjx.errors import ArchitectureMismatchError, CheckpointMissingError
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.workdir import prepare_workdir as _prepare_workdir
from esl_mjx.run.workdir import read_config as _read_config
from esl_mjx.models.policy import Params, Policy, init_policy
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.training import TrainState
from esl_mjx.data.windows import Normaliser

__all__ = ["prepare_workdir", "read_config", "CheckpointStore", "checkpoint_tree", "load_policy", "BEST_SUBDIR"]


def read_config(workdir: str | os.PathLike) -> RunConfig:
    """The :class:`RunConfig` of a single-task run directory (:func:`esl_mjx.run.workdir.read_config`)."""
    return _read_config(workdir, RunConfig)


def prepare_workdir(workdir: str | os.PathLike, cfg: RunConfig) -> pathlib.Path:
    """Creates ``workdir`` and writes the config, or checks that it holds a run of ``cfg``.

    Only ``steps`` may differ (train longer/shorter from the same run).
    """
    return _prepare_workdir(workdir, cfg, may_differ=("steps",))


BEST_SUBDIR = "best_checkpoint"  # selected parameters of a run, preferred by load_policy


def load_policy(run_dir: str | os.PathLike, expect_model: str | None = None) -> tuple[Policy, Params, RunConfig]:
    """Restores ``(policy, params, config)`` of a trained run from its directory.

    ``expect_model`` (e.g. ``"esl"``) is checked against the run's config before any compute.
    A run that selected its parameters (``train.sim --mode end_to_end`` keeps those of its lowest
    training loss in ``best_checkpoint/``) is restored from there; otherwise from the newest checkpoint.
    """
    cfg = read_config(run_dir)
    if expect_model is not None and cfg.model != expect_model:
        raise ArchitectureMismatchError(f"{str(run_dir)!r} holds a {cfg.model!r} run, not {expect_model!r}")
    store = CheckpointStore(run_dir, subdir=BEST_SUBDIR) if (pathlib.Path(run_dir) / BEST_SUBDIR).is_dir() else None
    if store is None or store.latest_step() is None:
        if store is not None:
            store.close()
        store = CheckpointStore(run_dir)
    if store.latest_step() is None:
        raise CheckpointMissingError(f"no checkpoint under {str(run_dir)!r}: train it first")
    norm0 = Normaliser(jnp.zeros(2, jnp.float32), jnp.ones((), jnp.float32))
    policy, params, _ = init_policy(cfg, norm0)
    # Only the normaliser and the parameters are needed: the optimiser state that follows them differs
    # between training modes (train.sim --train fine-tunes some modules under optax.multi_transform).
    params_only = TrainState(jnp.zeros((), jnp.int32), params["trainable"], (), None)
    saved = store.restore(checkpoint_tree(params_only, norm0), prefix=True)
    store.close()
    return policy, {"trainable": saved["state"].trainable, "fixed": params["fixed"], "norm": saved["norm"]}, cfg


def checkpoint_tree(state: TrainState, norm: Normaliser) -> dict[str, Any]:
    """What a checkpoint holds: the training state and the data normaliser."""
    return {"state": state, "norm": norm}
