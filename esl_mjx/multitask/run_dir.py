"""A multi-task run directory: the one workdir rule on a nested config, and its checkpoint folders.

The layout is every pipeline's (:mod:`esl_mjx.run.run_dir`, ``docs/run_layout.md``): ``config.json``, ``metrics.json``,
``rollouts.npz``, ``tb/``, the model's checkpoints under ``checkpoints/`` and the legacy held-out
model's (train protocol) under ``checkpoints_heldout/``; a held-out run without a fold holds one
such run per fold in ``folds/<k>/``. A rerun in the same folder resumes it; it may change
only :data:`MAY_DIFFER` (how long it trains, with the schedule the CLI derives from ``--steps``,
and what is evaluated): any other difference is another run, refused before any compute.

Folders written before this layout keep resuming: their flat ``config.json`` is read by
:meth:`MultiTaskConfig.from_dict`, and the newest checkpoint of an old ``ckpt/`` (or
``ckpt_heldout/``) is copied into the new folder once (:func:`adopt_old_checkpoint`).
"""

from __future__ import annotations

import os
import pathlib
import sys
from typing import Any

import jax
import numpy as np

from esl_mjx.errors import ArchitectureMismatchError
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.run.checkpoint_recovery import restore_newest_valid
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run import run_dir as _run_dir
from esl_mjx.run.run_dir import CHECKPOINTS

__all__ = ["MAY_DIFFER", "HELDOUT_CHECKPOINTS", "OLD_CHECKPOINTS", "prepare_run_dir", "read_config",
           "adopt_old_checkpoint"]

MAY_DIFFER = ("heldout", "run.optimiser.steps", "run.optimiser.decay_steps", "run.checkpoint_every",
              "run.evaluation.noise_scales", "run.evaluation.noise_repeats", "run.evaluation.latency_repeats")
HELDOUT_CHECKPOINTS = CHECKPOINTS + "_heldout"
OLD_CHECKPOINTS = {CHECKPOINTS: "ckpt", HELDOUT_CHECKPOINTS: "ckpt_heldout"}  # the layout before


def prepare_run_dir(workdir: str | os.PathLike, cfg: MultiTaskConfig) -> pathlib.Path:
    """:func:`~esl_mjx.run.run_dir.prepare_run_dir` of ``cfg`` with :data:`MAY_DIFFER` free; returns
    the absolute folder. :class:`WorkdirError` names the first fields that differ."""
    return _run_dir.prepare_run_dir(workdir, cfg, may_differ=MAY_DIFFER)


def read_config(run_dir: str | os.PathLike) -> MultiTaskConfig:
    """The :class:`MultiTaskConfig` of a multi-task run directory, either layout
    (:func:`esl_mjx.run.run_dir.read_config`)."""
    return _run_dir.read_config(run_dir, MultiTaskConfig)


def _restore_old(step_dir: pathlib.Path, template: Any) -> Any:
    """One checkpoint of the old layout (``{"00000": leaf, ...}`` by orbax's ``StandardCheckpointer``)."""
    import orbax.checkpoint as ocp

    leaves, treedef = jax.tree.flatten(template)
    stored = ocp.StandardCheckpointer().restore(step_dir.absolute())  # saved from NumPy: no device named
    got = [stored[k] for k in sorted(stored)]
    if len(got) != len(leaves) or any(np.shape(a) != np.shape(b) for a, b in zip(got, leaves)):
        raise ArchitectureMismatchError(f"old checkpoint {step_dir} ({len(got)} arrays) does not match this "
                                        f"model's {len(leaves)} arrays: written by another architecture")
    return jax.tree.unflatten(treedef, [np.asarray(a, np.asarray(b).dtype) for a, b in zip(got, leaves)])


def adopt_old_checkpoint(workdir: pathlib.Path, store: CheckpointStore, template: Any) -> None:
    """If ``store`` is empty and the old-layout folder beside it holds checkpoints, saves the newest
    readable one into ``store`` (one deprecation line on stderr); the old folder is left as it is."""
    old = workdir / OLD_CHECKPOINTS.get(store.directory.name, "")
    if store.latest_step() is not None or old == workdir or not old.is_dir():
        return
    steps = [int(p.name) for p in old.iterdir() if p.is_dir() and p.name.isdigit()]
    step, state = restore_newest_valid(steps, lambda s: _restore_old(old / str(s), template),
                                       lambda s: old / str(s), workdir / "corrupt_checkpoints")
    if step is not None:
        print(f"deprecated: {old} is the old checkpoint folder; its step {step} is copied to "
              f"{store.directory} (resume from there)", file=sys.stderr, flush=True)
        store.save(step, state)
