"""The run directory: one layout for every pipeline, its typed readers, and the one workdir rule.

Every pipeline (single-task ``esl_mjx.learn``, multi-task ``esl_mjx.multitask``, the simulated arm
``esl_mjx.sim``) writes the same files into its ``--workdir`` (``docs/run_layout.md``)::

    config.json        the run's config (written first; a rerun with another config is refused)
    metrics.json       the evaluation's numbers
    rollouts.npz       the drawings scored (``pred`` / ``demo`` arrays, or per-shape keys)
    checkpoints/       orbax checkpoints (:class:`~esl_mjx.run.checkpoint_store.CheckpointStore`)
    best_checkpoint/   the parameters a run selected (preferred by ``load_policy``)
    tb/                TensorBoard scalars

What only one pipeline keeps, and how it loads its own runs, lives in that pipeline's ``run_dir``
module (:mod:`esl_mjx.learn.run_dir`, :mod:`esl_mjx.multitask.run_dir`, :mod:`esl_mjx.sim.run_dir`),
each with its ``MAY_DIFFER`` and a ``prepare_run_dir(workdir, cfg)`` of the same signature.

Writers go through :mod:`esl_mjx.run.atomic_write`, so a crash never leaves a half file under
its final name; a file cut or overwritten by other means is refused here, not half-read:

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "metrics.json").write_text('{"frechet_mean": 1.')
>>> read_json(d / "metrics.json")
Traceback (most recent call last):
...
esl_mjx.errors.RunFileError: .../metrics.json is not valid JSON (truncated or damaged?): ...

The workdir rule (:func:`prepare_run_dir`): a fresh folder gets the config, a used one must hold a
run of the same config. A config is any frozen dataclass with ``to_dict()`` and a ``from_dict``
classmethod (every ``*Config`` of esl_mjx). Rerunning a command in its workdir resumes it; a rerun
with another config is refused before any compute, except in the fields the pipeline names as free
(``may_differ``: e.g. ``optimiser.steps``, to train longer from the same run).

>>> from esl_mjx.learn.config import OptimiserConfig, RunConfig
>>> d = tempfile.mkdtemp()
>>> _ = prepare_run_dir(d, RunConfig(model="ff", optimiser=OptimiserConfig(steps=10)), ("optimiser.steps",))
>>> _ = prepare_run_dir(d, RunConfig(model="ff", optimiser=OptimiserConfig(steps=20)), ("optimiser.steps",))
>>> prepare_run_dir(d, RunConfig(model="ff", seed=1), ("optimiser.steps",))
Traceback (most recent call last):
...
esl_mjx.errors.WorkdirError: '...' holds a run of another config (seed: 0 -> 1); use a new --workdir
>>> pipeline_of(d)
'lasa'
"""

from __future__ import annotations

import json
import os
import pathlib
import zipfile
from typing import Any, TypeVar

import numpy as np

from esl_mjx.errors import CheckpointMissingError, RunFileError, WorkdirError
from esl_mjx.run.atomic_write import write_json

__all__ = ["CONFIG", "METRICS", "ROLLOUTS", "CHECKPOINTS", "BEST_CHECKPOINT", "TB", "LASA_SUBRUN",
           "LEGACY_SIM_CONFIG", "PIPELINES", "read_json", "read_npz", "read_config", "prepare_run_dir", "flat_keys",
           "has_checkpoint", "nests_run", "pipeline_of"]

CONFIG, METRICS, ROLLOUTS, CHECKPOINTS, TB = "config.json", "metrics.json", "rollouts.npz", "checkpoints", "tb"
BEST_CHECKPOINT = "best_checkpoint"  # the parameters a run selected (sim end to end, a chosen step)
LASA_SUBRUN = "lasa"  # a kinematic sim run's training: a single-task run directory inside it
LEGACY_SIM_CONFIG = "sim_config.json"  # sim runs of the old layout: the sim's knobs beside the policy's config.json
PIPELINES = ("lasa", "multitask", "sim")  # what pipeline_of answers: train.lasa, train.lasa_multi, train.sim

C = TypeVar("C")


def read_json(path: str | os.PathLike, *, expect: type = dict) -> Any:
    """The JSON object in ``path``; :class:`RunFileError` if it is missing, cut or not a ``expect``."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RunFileError(f"{path} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise RunFileError(f"{path} cannot be read: {e}") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise RunFileError(f"{path} is not valid JSON (truncated or damaged?): {e.msg} at line {e.lineno}") from None
    if not isinstance(value, expect):
        raise RunFileError(f"{path} holds a JSON {type(value).__name__}, not a {expect.__name__}")
    return value


def read_npz(path: str | os.PathLike, keys: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, read whole; :class:`RunFileError` if it is missing,
    damaged, or lacks one of ``keys``."""
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise RunFileError(f"{path} does not exist") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise RunFileError(f"{path} is not a readable .npz (truncated or damaged?): {type(e).__name__}: {e}") from None
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise RunFileError(f"{path} lacks arrays {missing} (has {sorted(arrays)})")
    return arrays


def read_config(run_dir: str | os.PathLike, cls: type[C]) -> C:
    """The ``cls`` config stored in ``run_dir/config.json``: :class:`CheckpointMissingError` if there is
    none, :class:`RunFileError` naming the file if it is damaged or not a ``cls``."""
    path = pathlib.Path(run_dir) / CONFIG
    if not path.is_file():
        raise CheckpointMissingError(f"no {CONFIG} in run directory {str(run_dir)!r}")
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


def prepare_run_dir(workdir: str | os.PathLike, cfg: Any, may_differ: tuple[str, ...]) -> pathlib.Path:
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


def has_checkpoint(directory: str | os.PathLike) -> bool:
    """Whether ``directory`` holds a finished orbax step (opening a store would create the folder)."""
    directory = pathlib.Path(directory)
    return directory.is_dir() and any(p.name.isdigit() for p in directory.iterdir())


def nests_run(run_dir: str | os.PathLike) -> bool:
    """Whether ``run_dir/config.json`` holds its single-task RunConfig under ``"run"`` (a multi-task
    or sim run), not flat (a single-task run, or a sim run of the old layout). :class:`RunFileError`
    naming the file if it is damaged."""
    path = pathlib.Path(run_dir) / CONFIG
    return path.is_file() and isinstance(read_json(path).get("run"), dict)


def pipeline_of(run_dir: str | os.PathLike) -> str:
    """Which pipeline wrote ``run_dir``, one of :data:`PIPELINES`, from its ``config.json``: a
    multi-task config names its ``shapes`` (nested or in the flat layout it had before), a sim run
    nests its policy's config under ``"run"`` (or, in the old layout, keeps ``sim_config.json``
    beside it), anything else is single-task. :class:`CheckpointMissingError` naming the folder if
    it holds no ``config.json``, :class:`RunFileError` naming the file if it is damaged."""
    wd = pathlib.Path(run_dir)
    if not (wd / CONFIG).is_file():
        raise CheckpointMissingError(f"no {CONFIG} in run directory {str(run_dir)!r}")
    d = read_json(wd / CONFIG)
    if "shapes" in d:
        return "multitask"
    if isinstance(d.get("run"), dict) or (wd / LEGACY_SIM_CONFIG).is_file():
        return "sim"
    return "lasa"
