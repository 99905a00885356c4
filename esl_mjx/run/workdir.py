"""The one run-directory rule of every pipeline: a fresh folder gets the config, a used one
must hold a run of the same config.

A config is any frozen dataclass with ``to_dict()`` and a ``from_dict`` classmethod (every
``*Config`` of esl_mjx). Rerunning a command in its workdir resumes it; a rerun with another
config is refused before any compute, except in the fields the pipeline names as free
(``may_differ``: e.g. ``steps``, to train longer from the same run).

>>> import dataclasses, tempfile
>>> from esl_mjx.learn.config import RunConfig
>>> d = tempfile.mkdtemp()
>>> _ = prepare_workdir(d, RunConfig(model="ff", steps=10))
>>> _ = prepare_workdir(d, RunConfig(model="ff", steps=20))   # steps may differ
>>> prepare_workdir(d, RunConfig(model="ff", seed=1))
Traceback (most recent call last):
...
esl_mjx.errors.WorkdirError: '...' holds a run of another config (seed: 0 -> 1); use a new --workdir
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any, TypeVar

from esl_mjx.errors import CheckpointMissingError, RunFileError, WorkdirError
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_files import CONFIG, read_json

__all__ = ["prepare_workdir", "read_config", "flat_keys"]

C = TypeVar("C")


def read_config(workdir: str | os.PathLike, cls: type[C]) -> C:
    """The ``cls`` config stored in ``workdir/config.json``: :class:`CheckpointMissingError` if there is
    none, :class:`RunFileError` naming the file if it is damaged or not a ``cls``."""
    path = pathlib.Path(workdir) / CONFIG
    if not path.is_file():
        raise CheckpointMissingError(f"no {CONFIG} in run directory {str(workdir)!r}")
    d = read_json(path)
    try:
        return cls.from_dict(d)
    except (TypeError, ValueError) as e:  # InvalidConfigError is a ValueError
        raise RunFileError(f"{path} does not hold a {cls.__name__}: {e}") from None


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d))  # tuples -> lists, as stored


def flat_keys(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config dict by dotted keys: ``{"run": {"steps": 3}}`` -> ``{"run.steps": 3}``.

    >>> flat_keys({"run": {"steps": 3, "seed": 0}, "batch": 4})
    {'run.steps': 3, 'run.seed': 0, 'batch': 4}
    """
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(flat_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def prepare_workdir(workdir: str | os.PathLike, cfg: Any, may_differ: tuple[str, ...] = ("steps",)) -> pathlib.Path:
    """Creates ``workdir`` and writes ``cfg``, or checks that it holds a run of ``cfg``; returns its
    absolute path. Only the fields in ``may_differ`` may change between reruns: dotted names
    reach into a nested config (``"run.steps"``), a plain name frees that field and all below it."""
    wd = pathlib.Path(workdir).absolute()
    try:
        wd.mkdir(parents=True, exist_ok=True)
        if not os.access(wd, os.W_OK):
            raise PermissionError(f"not writable: {wd}")
    except OSError as e:
        raise WorkdirError(f"cannot write run directory {str(workdir)!r}: {e.strerror or e}") from None
    new = flat_keys(_plain(cfg.to_dict()))
    if (wd / CONFIG).is_file():
        old = flat_keys(_plain(read_config(wd, type(cfg)).to_dict()))
        free = tuple(may_differ)
        diff = sorted(k for k in new if not any(k == f or k.startswith(f + ".") for f in free) and old.get(k) != new[k])
        if diff:
            shown = ", ".join(f"{k}: {old.get(k)!r} -> {new[k]!r}" for k in diff[:4])
            raise WorkdirError(f"{str(workdir)!r} holds a run of another config ({shown}); use a new --workdir")
    write_json(wd / CONFIG, cfg.to_dict())
    return wd
