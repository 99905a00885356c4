"""Reading a run directory's files: a damaged or missing one is a typed error naming it.

Every pipeline writes the same layout (``docs/run_layout.md``)::

    config.json    the run's config (written first; a rerun with another config is refused)
    metrics.json   the evaluation's numbers
    rollouts.npz   the drawings scored (``pred`` / ``demo`` arrays, or per-shape keys)
    checkpoints/   orbax checkpoints (:class:`~esl_mjx.run.checkpoint_store.CheckpointStore`)
    tb/            TensorBoard scalars

Writers go through :mod:`esl_mjx.run.atomic_write`, so a crash never leaves a half file under
its final name; a file cut or overwritten by other means is refused here, not half-read.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "metrics.json").write_text('{"frechet_mean": 1.')
>>> read_json(d / "metrics.json")
Traceback (most recent call last):
...
esl_mjx.errors.RunFileError: .../metrics.json is not valid JSON (truncated or damaged?): ...
"""

from __future__ import annotations

import json
import os
import pathlib
import zipfile
from typing import Any

import numpy as np

from esl_mjx.errors import RunFileError

__all__ = ["CONFIG", "METRICS", "ROLLOUTS", "CHECKPOINTS", "TB", "read_json", "read_npz"]

CONFIG, METRICS, ROLLOUTS, CHECKPOINTS, TB = "config.json", "metrics.json", "rollouts.npz", "checkpoints", "tb"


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
