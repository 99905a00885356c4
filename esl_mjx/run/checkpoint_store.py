"""Orbax checkpoints of any pytree, resumable past damage: the one checkpoint store of every pipeline.

A checkpoint ``<workdir>/<subdir>/<step>`` holds the flat list of the tree's leaves; the tree's
structure comes back from a template (the caller's fresh state), so the store knows nothing of
models. Orbax writes to a temporary folder and renames it when complete: a crash never leaves a
half checkpoint under its final name. :meth:`CheckpointStore.restore_newest_valid` sets a damaged
one aside (:mod:`esl_mjx.run.checkpoint_recovery`) and falls back to the next older one; restored
arrays land on this process's first device, whatever device wrote them.

>>> import tempfile, jax.numpy as jnp
>>> store = CheckpointStore(tempfile.mkdtemp())
>>> store.save(3, {"w": jnp.arange(3.0)})
>>> store.restore_newest_valid({"w": jnp.zeros(3)})
(3, {'w': Array([0., 1., 2.], dtype=float32)})
>>> store.close()
"""

from __future__ import annotations

import logging
import os
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from esl_mjx.errors import ArchitectureMismatchError, CheckpointMissingError
from esl_mjx.run.checkpoint_recovery import restore_newest_valid
from esl_mjx.run.run_dir import CHECKPOINTS

__all__ = ["CheckpointStore"]


class CheckpointStore:
    """Orbax checkpoints of a pytree whose structure is given by a template."""

    def __init__(self, workdir: str | os.PathLike, max_to_keep: int = 2, subdir: str = CHECKPOINTS):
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
        and the next older one is tried (:mod:`esl_mjx.run.checkpoint_recovery`); a checkpoint of
        another architecture still raises :class:`ArchitectureMismatchError`.
        """
        steps = list(self.manager.all_steps())
        step, tree = restore_newest_valid(steps, lambda s: self.restore(template, s),
                                          lambda s: self.directory / str(s), self.directory.parent / "corrupt_checkpoints")
        if steps and step != max(steps):  # some were set aside: reopen so the manager forgets them
            self.manager.close()
            self.manager = ocp.CheckpointManager(self.directory, options=self._options)
        return step, tree

    def close(self) -> None:
        self.manager.close()
