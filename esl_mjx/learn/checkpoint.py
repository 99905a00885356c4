"""Run directories: the run's ``config.json``, orbax checkpoints, and :func:`load_policy`.

Layout of a single-task (LASA) run directory::

    config.json        the RunConfig (written first; a rerun with another config is refused)
    checkpoints/<step> orbax checkpoints of {"state": TrainState, "norm": Normaliser}
    metrics.json, rollouts.npz   written by the evaluation

A run whose ``config.json`` composes the policy's RunConfig under ``"run"`` (a sim run,
:class:`esl_mjx.sim.config.SimConfig`) keeps the policy in its own ``best_checkpoint/`` or
``checkpoints/`` (end to end), or, if it has none, in the LASA run directory ``lasa/`` inside it
(its kinematic training). Sim runs written before that layout hold the policy's RunConfig in
``config.json`` and the sim's knobs in ``sim_config.json``: still read, with a one-line notice.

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
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_files import CHECKPOINTS, CONFIG, read_json
from esl_mjx.run.workdir import prepare_workdir as _prepare_workdir
from esl_mjx.run.workdir import read_config as _read_config
from esl_mjx.models.policy import Params, Policy
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.training import TrainState
from esl_mjx.data.windows import Normaliser

__all__ = ["prepare_workdir", "read_config", "read_policy_config", "policy_dir", "CheckpointStore", "checkpoint_tree",
           "load_policy", "BEST_SUBDIR", "LASA_SUBRUN", "LEGACY_SIM_CONFIG"]


def read_config(workdir: str | os.PathLike) -> RunConfig:
    """The :class:`RunConfig` of a single-task run directory (:func:`esl_mjx.run.workdir.read_config`)."""
    return _read_config(workdir, RunConfig)


def prepare_workdir(workdir: str | os.PathLike, cfg: RunConfig) -> pathlib.Path:
    """Creates ``workdir`` and writes the config, or checks that it holds a run of ``cfg``.

    Only ``steps`` may differ (train longer/shorter from the same run).
    """
    return _prepare_workdir(workdir, cfg, may_differ=("steps",))


BEST_SUBDIR = "best_checkpoint"  # selected parameters of a run, preferred by load_policy
LASA_SUBRUN = "lasa"  # a sim run's kinematic training: a LASA run directory inside it
LEGACY_SIM_CONFIG = "sim_config.json"  # sim runs of the old layout: the sim's knobs beside the policy's config.json


def read_policy_config(run_dir: str | os.PathLike) -> RunConfig:
    """The policy's :class:`RunConfig` of a LASA run directory, or the ``"run"`` of a run whose
    ``config.json`` composes one (a sim run). :class:`RunFileError` naming the file if it is damaged."""
    path = pathlib.Path(run_dir) / CONFIG
    if path.is_file():
        d = read_json(path)
        if isinstance(d.get("run"), dict):
            try:
                return RunConfig.from_dict(d["run"])
            except (TypeError, ValueError) as e:  # InvalidConfigError is a ValueError
                raise RunFileError(f"{path} does not hold a RunConfig under 'run': {e}") from None
    return read_config(run_dir)


def _has_checkpoint(directory: pathlib.Path) -> bool:
    """Whether ``directory`` holds a finished orbax step (opening a store would create the folder)."""
    return directory.is_dir() and any(p.name.isdigit() for p in directory.iterdir())


def policy_dir(run_dir: str | os.PathLike) -> pathlib.Path:
    """The run directory whose checkpoints hold the policy of ``run_dir``: itself, or its ``lasa/``
    sub-run when it has no checkpoint of its own (a kinematic sim run)."""
    wd = pathlib.Path(run_dir)
    own = _has_checkpoint(wd / BEST_SUBDIR) or _has_checkpoint(wd / CHECKPOINTS)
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
    if (pathlib.Path(run_dir) / LEGACY_SIM_CONFIG).is_file() and not _composes_run(run_dir):
        print(f"note: {str(run_dir)!r} is a sim run of the old layout ({LEGACY_SIM_CONFIG}); "
              "train.sim now keeps its whole config in config.json", file=sys.stderr)
    wd = policy_dir(run_dir)
    store = CheckpointStore(wd, subdir=BEST_SUBDIR) if (wd / BEST_SUBDIR).is_dir() else None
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


def _composes_run(run_dir: str | os.PathLike) -> bool:
    return isinstance(read_json(pathlib.Path(run_dir) / CONFIG).get("run"), dict)


def checkpoint_tree(state: TrainState, norm: Normaliser) -> dict[str, Any]:
    """What a checkpoint holds: the training state and the data normaliser."""
    return {"state": state, "norm": norm}
