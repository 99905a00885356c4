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

import json
import logging
import os
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from esl_mjx.atomic_write import write_json
from esl_mjx.errors import ArchitectureMismatchError, CheckpointMissingError, WorkdirError
from esl_mjx.policy import Params, Policy, init_policy
from esl_mjx.run_config import RunConfig
from esl_mjx.training import TrainState
from esl_mjx.windows import Normaliser

__all__ = ["prepare_workdir", "read_config", "CheckpointStore", "checkpoint_tree", "load_policy", "BEST_SUBDIR"]


def read_config(workdir: str | os.PathLike) -> RunConfig:
    path = pathlib.Path(workdir) / "config.json"
    if not path.is_file():
        raise CheckpointMissingError(f"no config.json in run directory {str(workdir)!r}")
    return RunConfig.from_dict(json.loads(path.read_text()))


def prepare_workdir(workdir: str | os.PathLike, cfg: RunConfig) -> pathlib.Path:
    """Creates ``workdir`` and writes the config, or checks that it holds a run of ``cfg``.

    Only ``steps`` may differ (train longer/shorter from the same run).
    """
    wd = pathlib.Path(workdir).absolute()
    try:
        wd.mkdir(parents=True, exist_ok=True)
        if not os.access(wd, os.W_OK):
            raise PermissionError(f"not writable: {wd}")
    except OSError as e:
        raise WorkdirError(f"cannot write run directory {str(workdir)!r}: {e.strerror or e}") from None
    if (wd / "config.json").is_file():
        old = read_config(wd).to_dict()
        new = cfg.to_dict()
        diff = sorted(k for k in new if k != "steps" and old.get(k) != new[k])
        if diff:
            shown = ", ".join(f"{k}: {old.get(k)!r} -> {new[k]!r}" for k in diff[:4])
            raise WorkdirError(f"{str(workdir)!r} holds a run of another config ({shown}); use a new --workdir")
    write_json(wd / "config.json", cfg.to_dict())
    return wd


class CheckpointStore:
    """Orbax checkpoints of a pytree whose structure is given by a template."""

    def __init__(self, workdir: str | os.PathLike, max_to_keep: int = 2, subdir: str = "checkpoints"):
        self.directory = pathlib.Path(workdir).absolute() / subdir
        self._options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        self.manager = ocp.CheckpointManager(self.directory, options=self._options)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, step: int, tree: Any) -> None:
        leaves = [jnp.asarray(x) for x in jax.tree.leaves(tree)]
        self.manager.save(step, args=ocp.args.StandardSave({"leaves": leaves}))
        self.manager.wait_until_finished()

    def restore(self, template: Any, step: int | None = None, prefix: bool = False) -> Any:
        """The checkpoint at ``step`` (default latest) in the structure of ``template``.

        ``prefix=True``: ``template`` describes only the first leaves of what was saved (the
        normaliser, step and parameters of :func:`checkpoint_tree`, whatever optimiser state follows).
        """
        step = self.latest_step() if step is None else step
        if step is None:
            raise CheckpointMissingError(f"no checkpoint under {str(self.directory)!r}")
        leaves, treedef = jax.tree.flatten(template)
        stored = self._stored_leaves(step)  # [(shape, dtype)] as saved, or None where unreadable
        if stored is None:  # no metadata: the template must be the whole tree
            stored = [(tuple(jnp.shape(x)), jnp.asarray(x).dtype) for x in leaves]
        n = len(leaves)
        if len(stored) < n or (not prefix and len(stored) != n) or any(
                tuple(shape) != tuple(jnp.shape(x)) for (shape, _), x in zip(stored, leaves)):
            what = "does not start with" if prefix else "does not match"
            raise ArchitectureMismatchError(
                f"checkpoint {step} under {str(self.directory)!r} ({len(stored)} arrays) {what} this model's "
                f"{n} arrays: written by another architecture")
        # Restored onto this process's first device whatever device wrote it: a run trained on a
        # GPU is evaluated on a CPU-only machine (the saved sharding names cuda:0).
        device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        abstract = {"leaves": [jax.ShapeDtypeStruct(tuple(shape), dtype, sharding=device) for shape, dtype in stored]}
        got = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))["leaves"]
        return jax.tree.unflatten(treedef, [jnp.asarray(g, jnp.asarray(x).dtype) for g, x in zip(got, leaves)])

    def _stored_leaves(self, step: int) -> list[tuple[tuple[int, ...], Any]] | None:
        """Shapes and dtypes of the arrays saved at ``step``, read from orbax's array metadata."""
        absl = logging.getLogger("absl")
        level = absl.level
        absl.setLevel(logging.ERROR)  # orbax warns that the item folder has no step metadata of its own
        try:
            meta = ocp.StandardCheckpointer().metadata(self.directory / str(step) / "default")
            return [(tuple(m.shape), m.dtype) for m in meta.item_metadata["leaves"]]
        except (OSError, KeyError, TypeError, ValueError, AttributeError):
            return None
        finally:
            absl.setLevel(level)

    def restore_newest_valid(self, template: Any) -> tuple[int | None, Any]:
        """``(step, tree)`` of the newest checkpoint that restores, ``(None, None)`` if there is none.

        A damaged checkpoint is reported in one line, moved to ``<workdir>/corrupt_checkpoints``
        and the next older one is tried (:mod:`esl_mjx.checkpoint_recovery`); a checkpoint of
        another architecture still raises :class:`ArchitectureMismatchError`.
        """
        from esl_mjx.checkpoint_recovery import restore_newest_valid

        steps = list(self.manager.all_steps())
        step, tree = restore_newest_valid(steps, lambda s: self.restore(template, s),
                                          lambda s: self.directory / str(s), self.directory.parent / "corrupt_checkpoints")
        if steps and step != max(steps):  # some were set aside: reopen so the manager forgets them
            self.manager.close()
            self.manager = ocp.CheckpointManager(self.directory, options=self._options)
        return step, tree

    def close(self) -> None:
        self.manager.close()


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
