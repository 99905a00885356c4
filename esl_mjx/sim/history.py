"""The per-step record of an end-to-end run, resume-safe: ``train_history.json``.

Per step: the training-batch loss, the arms that diverged (masked out of the loss) and whether
the global-norm clip scaled the gradient down. The file is written before each training
checkpoint, and on resume the lists are cut at the checkpoint resumed from: after a fallback to
an older checkpoint the steps past it are redone, so nothing is counted twice.

>>> h = TrainHistory.fresh()
>>> h.record({"loss": 0.5, "diverged_arms": 1.0, "grad_norm": 2.0}, clip_norm=1.0)["clipped"]
1.0
>>> h.loss, h.diverged_arms, h.clipped
([0.5], [1], [1])
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import read_json

__all__ = ["TrainHistory"]


@dataclasses.dataclass
class TrainHistory:
    """Per-step lists of one run (steps ``0 .. len(loss) - 1``) and its selected step ``best``."""

    loss: list[float]
    diverged_arms: list[int]
    clipped: list[int]
    best: dict[str, Any] | None = None  # {"step", "loss", "score"} of the selected parameters

    @classmethod
    def fresh(cls) -> TrainHistory:
        return cls([], [], [])

    @classmethod
    def resume(cls, path: str | os.PathLike, start: int) -> TrainHistory:
        """The history of the steps before ``start`` (those of an earlier process), or a fresh one."""
        if not start or not os.path.isfile(path):
            return cls.fresh()
        old = read_json(path)
        return cls(old["loss"][:start], old["diverged_arms"][:start], old.get("clipped", [])[:start], old.get("best"))

    def record(self, m: dict[str, float], clip_norm: float) -> dict[str, float]:
        """Appends step metrics ``m`` (``loss``, ``diverged_arms``, ``grad_norm``); returns ``m`` with
        ``clipped`` (optax clips by global norm before AdamW: the norm before clipping says whether it did)."""
        m = {**m, "clipped": float(m["grad_norm"] > clip_norm)}
        self.loss.append(m["loss"])
        self.diverged_arms.append(int(m["diverged_arms"]))
        self.clipped.append(int(m["clipped"]))
        return m

    def save(self, path: str | os.PathLike, step: int) -> None:
        write_json(path, {"step": step, "loss": self.loss, "diverged_arms": self.diverged_arms,
                          "clipped": self.clipped, "best": self.best})
