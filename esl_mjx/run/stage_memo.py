"""The finished stages of a long choice, kept in one JSON file so that an interrupted run redoes only
the stage it was in.

A multi-task run chooses its reservoir, λ and BPTT recipe before it trains (tens of minutes on a CPU:
14 inner ridge fits, 3 fine-tunes). Each stage is a pure function of the run's config (one workdir
holds one config) and its results are numbers, so a stage's result is written when it ends and read
back on a rerun instead of computed. Every value goes through JSON both times (tuples become lists),
so a resumed choice is the same object as an uninterrupted one.

>>> import pathlib, tempfile
>>> path = pathlib.Path(tempfile.mkdtemp()) / "progress.json"
>>> memo = StageMemo(path)
>>> memo("fold0", lambda: (1.5, 2.0))
[1.5, 2.0]
>>> StageMemo(path).scope("grid1/")("fold0", lambda: [9.0])   # another key: computed
[9.0]
>>> StageMemo(path)("fold0", lambda: 1 / 0)                    # read back, not computed
[1.5, 2.0]
>>> sorted(StageMemo(path).keys())
['fold0', 'grid1/fold0']
>>> StageMemo(path).clear(); path.exists()
False
"""

from __future__ import annotations

import json
import os
import pathlib
from collections.abc import Callable
from typing import Any

from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import read_json

__all__ = ["StageMemo"]


class StageMemo:
    """``memo(key, compute)``: the value kept under ``key``, else ``compute()`` kept (and written) under it.

    ``path`` ``None`` keeps values in memory only (a call without a run folder). :meth:`scope` gives a
    view whose keys carry a prefix (one stage inside another); :meth:`clear` removes the file once the
    whole choice is written elsewhere. A damaged file is a :class:`~esl_mjx.errors.RunFileError`
    naming it (:func:`~esl_mjx.run.run_dir.read_json`).
    """

    def __init__(self, path: str | os.PathLike | None = None, *, _values: dict | None = None, _prefix: str = ""):
        self.path = None if path is None else pathlib.Path(path)
        if _values is None:
            _values = read_json(self.path) if self.path is not None and self.path.is_file() else {}
        self._values, self._prefix = _values, _prefix

    def __call__(self, key: str, compute: Callable[[], Any]) -> Any:
        key = self._prefix + key
        if key not in self._values:
            self._values[key] = json.loads(json.dumps(compute()))
            if self.path is not None:
                write_json(self.path, self._values)
        return self._values[key]

    def __contains__(self, key: str) -> bool:
        return self._prefix + key in self._values

    def scope(self, prefix: str) -> StageMemo:
        """The same store, every key prefixed by ``prefix``."""
        return StageMemo(self.path, _values=self._values, _prefix=self._prefix + prefix)

    def keys(self) -> list[str]:
        return list(self._values)

    def clear(self) -> None:
        self._values.clear()
        if self.path is not None:
            self.path.unlink(missing_ok=True)
