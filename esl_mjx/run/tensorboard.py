"""TensorBoard scalars of a run, under ``workdir/tb``: the one writer every pipeline uses.

Tags are the same in every pipeline (LASA, multi-task, sim): ``train/loss``, ``train/lr`` (the
schedule's base rate, before any per-module factor), ``train/grad_norm`` (global norm before
clipping), ``train/clipped`` (1 where the clip scaled the gradient down), each at step ``i + 1``
(after the update of step ``i``), and ``eval/frechet_mean`` at the last step. A pipeline may add
its own (sim: ``train/diverged_arms``, ``select/loss``; multi-task: ``heldout/...``).

Values may be device scalars: :meth:`ScalarLog.add` only keeps them, and :meth:`ScalarLog.flush`
reads them back and writes them. A training loop flushes at its checkpoints, so it never waits for
the device in between, and a run killed and resumed logs each step once (the steps after the last
checkpoint are neither flushed nor kept, and are redone).
"""

from __future__ import annotations

import os
from typing import Any

from esl_mjx.run.run_dir import TB

__all__ = ["ScalarLog"]


class ScalarLog:
    """Buffered ``prefix/name`` scalars of ``workdir/tb`` (tensorboardX event files)."""

    def __init__(self, workdir: str | os.PathLike):
        from tensorboardX import SummaryWriter  # imported here: ``esl_mjx.run`` stays light

        self.writer = SummaryWriter(os.path.join(os.fspath(workdir), TB))
        self._pending: list[tuple[str, Any, int]] = []

    def add(self, step: int, values: dict[str, Any], prefix: str = "train") -> None:
        """Keeps ``values`` (numbers or device scalars) for step ``step``; written at :meth:`flush`."""
        self._pending.extend((f"{prefix}/{k}", v, int(step)) for k, v in values.items())

    def flush(self) -> None:
        """Reads the kept values back (this waits for the device) and writes them."""
        for tag, value, step in self._pending:
            self.writer.add_scalar(tag, float(value), step)
        self._pending = []
        self.writer.flush()

    def write(self, step: int, values: dict[str, Any], prefix: str = "train") -> None:
        """:meth:`add` then :meth:`flush`: for values that are on the host already."""
        self.add(step, values, prefix)
        self.flush()

    def close(self) -> None:
        """Flushes and closes the event file."""
        self.flush()
        self.writer.close()

    def __enter__(self) -> ScalarLog:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:  # the steps since the last checkpoint are redone on resume: not logged now
            self._pending = []
        self.close()
