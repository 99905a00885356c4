"""Resuming past a damaged checkpoint: try the newest, fall back to older ones, set bad ones aside.

Orbax writes a checkpoint to a temporary folder and renames it when complete, so a crash
alone never leaves a half checkpoint under its final name. A disk fault, a full disk or a
careless ``truncate`` still can: restoring it then fails deep in TensorStore. These helpers
catch that, print one line naming the bad step, move it to ``<workdir>/corrupt_checkpoints/``
(so the next save of the same step can succeed) and restore the next older one; at most
one checkpoint interval of work is lost per bad checkpoint.
"""

from __future__ import annotations

import pathlib
import shutil
import sys
from collections.abc import Callable
from typing import Any

from esl_mjx.errors import ArchitectureMismatchError

__all__ = ["quarantine", "restore_newest_valid"]


def quarantine(step_dir: pathlib.Path, bad_root: pathlib.Path) -> pathlib.Path:
    """Moves a damaged checkpoint folder ``step_dir`` under ``bad_root`` (unique name); returns it."""
    bad_root.mkdir(parents=True, exist_ok=True)
    dest, i = bad_root / step_dir.name, 1
    while dest.exists():
        dest, i = bad_root / f"{step_dir.name}.{i}", i + 1
    shutil.move(str(step_dir), str(dest))
    return dest


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def restore_newest_valid(steps: list[int], restore: Callable[[int], Any], step_dir: Callable[[int], pathlib.Path],
                         bad_root: pathlib.Path, log: Callable[[str], None] = _say) -> tuple[int | None, Any]:
    """``(step, tree)`` of the newest checkpoint in ``steps`` that restores; ``(None, None)`` if none does.

    ``restore(step)`` loads one; an :class:`ArchitectureMismatchError` (a run of another
    model, not damage) propagates. Every other failure is reported through ``log`` and the
    checkpoint is quarantined before the next older step is tried.
    """
    for step in sorted(steps, reverse=True):
        try:
            return step, restore(step)
        except ArchitectureMismatchError:
            raise
        except Exception as e:  # noqa: BLE001  (any read failure of damaged files)
            first = (str(e).strip().splitlines() or [type(e).__name__])[0][:160]
            dest = quarantine(step_dir(step), bad_root)
            log(f"warning: checkpoint {step} is unreadable ({type(e).__name__}: {first}); moved to {dest}, "
                f"trying an older one")
    return None, None
