"""Resumable multi-task runs: the run's architecture record and orbax checkpoints of the train state.

``<workdir>/config.json`` records the run's config when it starts. A later run in the same
folder must describe the same architecture (model, shapes, conditioner and reservoir
sizes): otherwise :class:`~esl_mjx.errors.ArchitectureMismatchError` names the first field
that differs, before anything is built or restored. Checkpoints are orbax
``StandardCheckpointer`` folders ``<workdir>/<name>/<step>``, written whole or not at all
(orbax renames a finished temporary folder); the newest one is resumed.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import jax
import numpy as np

from esl_mjx.run import atomic_write
from esl_mjx.errors import ArchitectureMismatchError
from esl_mjx.multitask.config import MultiTaskConfig

__all__ = ["ARCHITECTURE_FIELDS", "check_workdir", "latest_step", "all_steps", "save", "restore", "restore_latest"]

# What fixes the parameter tree: a checkpoint from a run differing in any of these is refused.
ARCHITECTURE_FIELDS = ("model", "shapes", "d_model", "heads", "depth", "widths", "image_size", "hidden",
                       "overrides")


def _same_tree(cfg: dict, name: str):
    """FF and FF + ensembling share one parameter tree (ensembling only changes the rollout)."""
    value = cfg.get(name)
    return "ff" if name == "model" and value == "ff_ens" else value


def check_workdir(cfg: MultiTaskConfig, workdir: pathlib.Path) -> None:
    """Writes ``config.json`` on a fresh folder; refuses one made by another architecture."""
    path = workdir / "config.json"
    if path.is_file():
        old = json.loads(path.read_text())
        new = json.loads(json.dumps(cfg.to_dict()))  # tuples -> lists, as stored
        for name in ARCHITECTURE_FIELDS:
            if _same_tree(old, name) != _same_tree(new, name):
                raise ArchitectureMismatchError(
                    f"{workdir} holds a run of another architecture: {name}={old.get(name)!r} there, "
                    f"{new.get(name)!r} asked; use a fresh --workdir")
    atomic_write.write_json(path, cfg.to_dict())


def all_steps(ckpt_dir: pathlib.Path) -> list[int]:
    """The finished checkpoint steps under ``ckpt_dir`` (orbax's temporary folders are not digits)."""
    if not ckpt_dir.is_dir():
        return []
    return sorted(int(p.name) for p in ckpt_dir.iterdir() if p.is_dir() and p.name.isdigit())


def latest_step(ckpt_dir: pathlib.Path) -> int | None:
    """The newest finished checkpoint step under ``ckpt_dir``, or ``None``."""
    steps = all_steps(ckpt_dir)
    return max(steps) if steps else None


def restore_latest(ckpt_dir: pathlib.Path, like: Any, log=None) -> tuple[int | None, Any]:
    """``(step, state)`` of the newest checkpoint that restores; a damaged one is reported and set
    aside under ``<ckpt_dir>_corrupt/`` (:mod:`esl_mjx.run.checkpoint_recovery`). ``(None, None)``: none."""
    from esl_mjx.run.checkpoint_recovery import restore_newest_valid

    kw = {} if log is None else {"log": log}
    return restore_newest_valid(all_steps(ckpt_dir), lambda s: restore(ckpt_dir, s, like),
                                lambda s: ckpt_dir / str(s), ckpt_dir.with_name(ckpt_dir.name + "_corrupt"), **kw)


def _checkpointer():
    import orbax.checkpoint as ocp  # imported late: only runs that checkpoint need it

    return ocp.StandardCheckpointer()


def save(ckpt_dir: pathlib.Path, step: int, state: Any) -> None:
    """Saves the pytree ``state`` as checkpoint ``step`` (blocking until it is on disk)."""
    leaves = {f"{i:05d}": np.asarray(a) for i, a in enumerate(jax.tree.leaves(state))}
    ckpt = _checkpointer()
    ckpt.save((ckpt_dir / str(step)).absolute(), leaves, force=True)
    ckpt.wait_until_finished()


def restore(ckpt_dir: pathlib.Path, step: int, like: Any) -> Any:
    """Restores checkpoint ``step`` into the structure of ``like``; a tree mismatch is refused."""
    like_leaves, treedef = jax.tree.flatten(like)
    path = (ckpt_dir / str(step)).absolute()
    stored = _checkpointer().restore(path)  # {index: array}, as saved
    got = [stored[k] for k in sorted(stored)]
    if len(got) != len(like_leaves):
        raise ArchitectureMismatchError(f"checkpoint {path} holds {len(got)} arrays, this model {len(like_leaves)}")
    for i, (a, b) in enumerate(zip(got, like_leaves)):
        if np.shape(a) != np.shape(b):
            raise ArchitectureMismatchError(f"checkpoint {path} array {i} has shape {np.shape(a)}, "
                                            f"this model {np.shape(b)}")
    return jax.tree.unflatten(treedef, [np.asarray(a, np.asarray(b).dtype) for a, b in zip(got, like_leaves)])
