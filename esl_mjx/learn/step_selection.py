"""How many BPTT steps to keep, chosen on a training demo the objective never saw (nested early stopping).

``RunConfig.bptt.selection="inner_demo"`` (with ``bptt.objective="inner_folds"``): the last training demo
v is taken out of the variable-projection objective, which then runs on the other training demos.
Every ``checkpoint_every`` steps, and at step 0 (the ridge warm start itself), the candidate f_θ
is scored by v's closed-loop Fréchet, drawn by the ridge readout fitted on the objective's demos
only; the candidate with the lowest score is kept (step 0 included, so selection can refuse BPTT).
The kept f_θ gets its linear path refitted on every training demo, v included, and is saved in
``best_checkpoint/`` (which :func:`esl_mjx.learn.run_dir.load_policy` prefers). The scored
demos of a held-out run are never seen, so the choice is nested.

The record ``bptt_selection.json`` holds ``validation_demo``, ``history`` ([step, Fréchet] of every
candidate) and ``best_step``; candidates' parameters live in ``selection/`` (two kept). The record
is written before each training checkpoint, so a resumed run keeps the candidates up to the
checkpoint it restarts from and redoes the rest.

>>> best_of([[0, 3.1], [10, 2.9], [20, 3.0]])
[10, 2.9]
>>> best_of([[0, 2.0], [10, 2.0]])  # ties keep the earlier (fewer steps)
[0, 2.0]
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

import jax.numpy as jnp

from esl_mjx.learn.run_dir import checkpoint_tree
from esl_mjx.learn.training import TrainState
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import BEST_CHECKPOINT, read_json

__all__ = ["RECORD", "CANDIDATES", "best_of", "StepSelection"]

RECORD, CANDIDATES = "bptt_selection.json", "selection"


def best_of(history: list[list[float]]) -> list[float]:
    """The ``[step, score]`` with the lowest score; the earliest among equals."""
    return min(history, key=lambda h: (h[1], h[0]))


class StepSelection:
    """The candidates of one run so far, their best parameters and where they are kept."""

    def __init__(self, workdir: str | os.PathLike, validation_demo: int, resumed_step: int):
        self.workdir = pathlib.Path(workdir)
        path = self.workdir / RECORD
        rec = read_json(path) if path.is_file() else {"history": []}
        self.validation_demo = validation_demo
        self.history = [h for h in rec["history"] if h[0] <= resumed_step]  # later ones are redone
        self.store = CheckpointStore(self.workdir, max_to_keep=2, subdir=CANDIDATES)
        best = best_of(self.history)[0] if self.history else None
        for s in list(self.store.manager.all_steps()):
            if s != best:
                self.store.manager.delete(s)

    def seen(self, step: int) -> bool:
        return any(h[0] == step for h in self.history)

    def consider(self, step: int, score: float, state: TrainState, norm) -> None:
        """Records candidate ``step``; keeps ``state``'s parameters if ``score`` is the best so far."""
        if not self.history or (score, step) < tuple(best_of(self.history))[::-1]:
            self.store.save(step, checkpoint_tree(state._replace(step=jnp.asarray(step, jnp.int32)), norm))
        self.history.append([int(step), float(score)])
        write_json(self.workdir / RECORD, self.record())

    def record(self) -> dict[str, Any]:
        return {"validation_demo": self.validation_demo, "history": self.history,
                "best_step": int(best_of(self.history)[0]) if self.history else None}

    def best(self, template: TrainState, norm) -> TrainState:
        """The training state of the best candidate (in the structure of ``template``)."""
        step = int(best_of(self.history)[0])
        return self.store.restore(checkpoint_tree(template, norm), step=step)["state"]

    def keep(self, state: TrainState, norm) -> None:
        """Saves the run's final parameters (the best candidate, refitted) where load_policy looks first."""
        store = CheckpointStore(self.workdir, max_to_keep=1, subdir=BEST_CHECKPOINT)
        store.save(int(state.step), checkpoint_tree(state, norm))
        store.close()
        self.store.close()
