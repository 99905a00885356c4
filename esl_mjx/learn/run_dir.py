"""A single-task (LASA) run directory: its workdir rule, its config, and :func:`load_policy`.

Layout (every pipeline's, :mod:`esl_mjx.run.run_dir`)::

    config.json        the RunConfig (written first; a rerun with another config is refused)
    checkpoints/<step> orbax checkpoints of {"state": TrainState, "norm": Normaliser}
    metrics.json, rollouts.npz   written by the evaluation

:func:`load_policy` also reads the policy of a sim run (:mod:`esl_mjx.sim.run_dir`), whose
``config.json`` nests the policy's RunConfig under ``"run"``: from its own ``best_checkpoint/`` or
``checkpoints/`` (end to end), or, if it has none, from the single-task run directory ``lasa/``
inside it (its kinematic training). Sim runs written before that layout hold the policy's RunConfig
in ``config.json`` and the sim's knobs in ``sim_config.json``: still read, with a one-line notice.

Orbax writes each checkpoint to a temporary folder and renames it when complete, so a
crash never leaves a half checkpoint under its final name; rerunning the same command
resumes from the latest step. The fixed reservoir is not stored: it is rebuilt from the
config's seed, which is deterministic (tested).
"""

from __future__ import annotations

import os
import pathlib
import sys
from typing import Any

import jax.numpy as jnp

from esl_mjx.errors import ArchitectureMismatchError, CheckpointMissingError, RunFileError
from esl_mjx.run import run_dir as _run_dir
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import (BEST_CHECKPOINT, CHECKPOINTS, CONFIG, LASA_SUBRUN, LEGACY_SIM_CONFIG, has_checkpoint,
                                 nests_run, pipeline_of, read_json)
from esl_mjx.models.policy import Params, Policy
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.training import TrainState
from esl_mjx.data.windows import Normaliser

__all__ = ["MAY_DIFFER", "prepare_run_dir", "read_config", "read_policy_config", "policy_dir", "checkpoint_tree",
           "load_policy"]

MAY_DIFFER = ("optimiser.steps",)  # train longer (or shorter) from the same run


def read_config(run_dir: str | os.PathLike) -> RunConfig:
    """The :class:`RunConfig` of a single-task run directory (:func:`esl_mjx.run.run_dir.read_config`)."""
    return _run_dir.read_config(run_dir, RunConfig)


def prepare_run_dir(workdir: str | os.PathLike, cfg: RunConfig) -> pathlib.Path:
    """Creates ``workdir`` and writes the config, or checks that it holds a run of ``cfg`` (only
    :data:`MAY_DIFFER` may change); returns its absolute path."""
    return _run_dir.prepare_run_dir(workdir, cfg, may_differ=MAY_DIFFER)


def read_policy_config(run_dir: str | os.PathLike) -> RunConfig:
    """The policy's :class:`RunConfig` of a LASA run directory, or the ``"run"`` of a sim run's
    ``config.json``. :class:`RunFileError` naming the file if it is damaged,
    :class:`ArchitectureMismatchError` naming the folder if it holds a multi-task run (no policy of
    this interface)."""
    path = pathlib.Path(run_dir) / CONFIG
    if path.is_file():
        if pipeline_of(run_dir) == "multitask":
            raise ArchitectureMismatchError(f"{str(run_dir)!r} holds a multi-task run (train.lasa_multi), "
                                            "not a single-task or sim policy")
        d = read_json(path)
        if isinstance(d.get("run"), dict):
            try:
                return RunConfig.from_dict(d["run"])
            except (TypeError, ValueError) as e:  # InvalidConfigError is a ValueError
                raise RunFileError(f"{path} does not hold a RunConfig under 'run': {e}") from None
    return read_config(run_dir)


def policy_dir(run_dir: str | os.PathLike) -> pathlib.Path:
    """The run directory whose checkpoints hold the policy of ``run_dir``: itself, or its ``lasa/``
    sub-run when it has no checkpoint of its own (a kinematic sim run)."""
    wd = pathlib.Path(run_dir)
    own = has_checkpoint(wd / BEST_CHECKPOINT) or has_checkpoint(wd / CHECKPOINTS)
    return wd / LASA_SUBRUN if not own and (wd / LASA_SUBRUN / CONFIG).is_file() else wd


def load_policy(run_dir: str | os.PathLike, expect_model: str | None = None) -> tuple[Policy, Params, RunConfig]:
    """Restores ``(policy, params, config)`` of a trained run (LASA or sim) from its directory.

    ``expect_model`` (e.g. ``"esl"``) is checked against the run's config before any compute.
    A run that selected its parameters (``train.sim --mode end_to_end`` keeps those of its best
    training score in ``best_checkpoint/``) is restored from there; otherwise from the newest checkpoint.
    """
    cfg = read_policy_config(run_dir)
    if expect_model is not None and cfg.model != expect_model:
        raise ArchitectureMismatchError(f"{str(run_dir)!r} holds a {cfg.model!r} run, not {expect_model!r}")
    if (pathlib.Path(run_dir) / LEGACY_SIM_CONFIG).is_file() and not nests_run(run_dir):
        print(f"note: {str(run_dir)!r} is a sim run of the old layout ({LEGACY_SIM_CONFIG}); "
              "train.sim now keeps its whole config in config.json", file=sys.stderr)
    wd = policy_dir(run_dir)
    store = CheckpointStore(wd, subdir=BEST_CHECKPOINT) if (wd / BEST_CHECKPOINT).is_dir() else None
    if store is None or store.latest_step() is None:
        if store is not None:
            store.close()
        store = CheckpointStore(wd)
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
