"""Which parameters an end-to-end run keeps: those of its best training score, in ``best_checkpoint/``.

The loss of step ``i`` is that of the parameters *before* its update (a fresh batch of noise every
step), so the parameters of the best score seen are kept; step 0 is the start policy itself. The
score of a candidate is its masked loss plus ``diverged_penalty`` times the fraction of its arms
that diverged (the masked loss alone prefers parameters whose hard arms diverge and drop out of
it). With ``select_batch``, only every ``select_every``-th step is a candidate, scored on one fixed
validation batch. The best parameters are written only together with a training checkpoint (kept
on the device in between), the history before that checkpoint, and two best steps are kept: a
kill at any point resumes to the same selection as an uninterrupted run.

>>> selection_score({"loss": 0.2, "valid_arms": 3.0, "diverged_arms": 1.0}, diverged_penalty=1.0)
0.45
"""

from __future__ import annotations

import os
from typing import Any

import jax.numpy as jnp

from esl_mjx.learn.run_dir import checkpoint_tree
from esl_mjx.learn.training import TrainState
from esl_mjx.run.checkpoint_store import CheckpointStore
from esl_mjx.run.run_dir import BEST_CHECKPOINT
from esl_mjx.sim.config import SimConfig

__all__ = ["selection_score", "improves", "Selection"]


def selection_score(m: dict[str, float], diverged_penalty: float) -> float:
    """``loss + diverged_penalty * diverged / (valid + diverged)`` of one candidate's metrics."""
    return m["loss"] + diverged_penalty * m["diverged_arms"] / (m["valid_arms"] + m["diverged_arms"])


def improves(step: int, scored: dict[str, float], best: dict[str, Any] | None,
             diverged_penalty: float) -> dict[str, Any] | None:
    """The new best record ``{"step", "loss", "score"}`` if the candidate of ``step`` (its metrics ``scored``)
    beats ``best`` (``None``: nothing yet), else ``None``; a candidate with no valid arm never does.

    >>> improves(5, {"loss": 0.2, "valid_arms": 4.0, "diverged_arms": 0.0}, {"step": 0, "loss": 0.3, "score": 0.3}, 1.0)
    {'step': 5, 'loss': 0.2, 'score': 0.2}
    >>> improves(5, {"loss": 0.0, "valid_arms": 0.0, "diverged_arms": 4.0}, None, 1.0) is None
    True
    """
    if not scored["valid_arms"] > 0:
        return None
    score = selection_score(scored, diverged_penalty)
    if best is None or score < best.get("score", best["loss"]):
        return {"step": step, "loss": scored["loss"], "score": score}
    return None


class Selection:
    """The best candidate of a run so far, its parameters, and their store (``None`` without ``select_best``)."""

    def __init__(self, config: SimConfig, workdir: str | os.PathLike, best: dict[str, Any] | None):
        self.config, self.best, self.params, self.unsaved = config, best, None, False
        self.store = CheckpointStore(workdir, max_to_keep=2, subdir=BEST_CHECKPOINT) if config.select_best else None
        if self.store is not None:  # a best saved after the resumed-from checkpoint is redone, not kept
            for s in list(self.store.manager.all_steps()):
                if best is None or s != best["step"]:
                    self.store.manager.delete(s)

    def is_candidate(self, step: int) -> bool:
        """Whether the parameters before ``step``'s update compete (every step, or every ``select_every``-th)."""
        c = self.config
        return self.store is not None and (not c.select_batch or step % c.select_every == 0)

    def consider(self, step: int, scored: dict[str, float] | None, params: Any) -> None:
        """Keeps ``params`` (the parameters before ``step``'s update) if their metrics ``scored`` beat the best."""
        new = None if scored is None else improves(step, scored, self.best, self.config.diverged_penalty)
        if new is not None:
            self.best, self.params, self.unsaved = new, params, True

    def save(self, state: TrainState, norm) -> None:
        """Writes a best found since the last save (call right before a training checkpoint)."""
        if self.unsaved:
            best = state._replace(step=jnp.asarray(self.best["step"], jnp.int32), trainable=self.params)
            self.store.save(self.best["step"], checkpoint_tree(best, norm))
            self.unsaved = False

    def kept(self, template: Any, final: Any) -> Any:
        """The parameters the run keeps: the selected ones (possibly found by an earlier process), else ``final``."""
        if self.store is None:
            return final
        if self.best is not None:
            final = self.store.restore(template)["state"].trainable
        self.store.close()
        return final
