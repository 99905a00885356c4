"""Choosing the ridge λ of a multi-task readout without the scored demos: leave one training demo out.

The multi-task form of :mod:`esl_mjx.learn.ridge_selection` (its record layout). For each training
demo position j (the 6 of a held-out fold, the 7 of the train protocol), demo j of *every* shape is
set aside (:func:`inner_data`); the readout (the ESN's, or the linear path of the ESL's warm start) is
fitted on the other demos' teacher-forced states at every λ of ``run.readout.warm_ridges``, and the model
draws demo j of every shape closed loop from its start. λ's score is the mean Fréchet over the j
(and over ``run.readout.warm_score_noise``, one noisy drawing per demo each); the lowest wins (the first of
equals). The scored demos never enter; the caller refits the chosen λ on every training demo.

An inner fold is built as an outer one is (:func:`esl_mjx.multitask.training.prepare_data`): the
character images are drawn again from the demos it fits, so the demo it draws is not in its image,
as a scored held-out demo is not in the run's. The normaliser stays the run's (the single-task
selection keeps it too): the windows are the run's own, sliced. One Gram matrix per inner fold
serves the whole grid (:func:`esl_mjx.models.esn.ridge_path`). With a ``memo``
(:class:`~esl_mjx.run.stage_memo.StageMemo`) each inner fold's scores are kept as it ends, so an
interrupted run fits only the folds it had not finished.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.esn import ridge_path
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import evaluate_drawings, make_params
from esl_mjx.multitask.model import make_multitask_policy
from esl_mjx.run.stage_memo import StageMemo

__all__ = ["inner_data", "select_ridge"]


def inner_data(cfg: MultiTaskConfig, data: mtt.MultiTaskData, j: int) -> mtt.MultiTaskData:
    """``data`` without its training demo position ``j`` of every shape: windows sliced, images drawn
    again from the demos left (module docstring), the normaliser kept."""
    d = data.train_ids.shape[1]
    if not 0 <= j < d or d < 2:
        raise InvalidConfigError(f"inner fold {j}: needs 0 <= j < {d} training demos, and at least 2 of them")
    keep = [k for k in range(d) if k != j]
    ids = data.train_ids[:, keep]
    demos = np.take_along_axis(data.demos, ids[:, :, None, None], axis=1)
    return data._replace(train_ids=ids, inputs=data.inputs[:, keep], targets=data.targets[:, keep],
                         images=jnp.asarray(mtt.demo_images(demos, cfg.image_size)))


def select_ridge(cfg: MultiTaskConfig, graphdef: nnx.GraphDef, trainable: nnx.State, fixed: nnx.State,
                 data: mtt.MultiTaskData, log: Callable[[str], None] = print, memo: StageMemo | None = None
                 ) -> tuple[float, dict]:
    """``(λ, record)`` for the ridge fit of ``cfg.run.model`` (``"esn"``, or ``"esl"`` with a warm start) whose
    fresh state is ``(graphdef, trainable, fixed)``. One λ in the grid (or none: ``run.readout.ridge``): that one,
    record ``{"ridge", "selection": "fixed"}``; else ``{"ridge", "score", "selection": "inner_folds",
    "grid", "by_ridge": {λ: {"score", "inner_fold_frechet": [...]}}}``. ``memo``: the finished inner folds
    (keys ``inner_fold<j>``: one score per λ of the grid), read back instead of refitted."""
    run = cfg.run
    grid = tuple(run.readout.warm_ridges) or (run.readout.ridge,)
    if len(grid) == 1:
        return grid[0], {"ridge": grid[0], "selection": "fixed"}
    if run.readout.ridge_selection != "inner_folds":  # scoring a fit on its own demos is the single-task habit only
        raise InvalidConfigError(f"ridge_selection={run.readout.ridge_selection!r}: a multi-task λ grid is chosen by "
                                 "'inner_folds'")
    name, memo = run.model, memo or StageMemo()
    policy = make_multitask_policy(cfg, graphdef)  # one policy object: its drawing compiles once
    model = nnx.merge(graphdef, trainable, fixed, copy=True)
    val = mtt.training_demos(data)  # (S, D, T, 2)

    def inner_fold(j: int) -> list[float]:  # one score per λ: fit on the demos but j, draw demo j
        sub = inner_data(cfg, data, j)
        xs, ys = mtt.readout_states(model, name, sub, run.data.input_noise, run.data.noise_from_window, seed=run.seed)
        out = []
        for w, b in ridge_path(xs, ys, grid):
            mtt.set_linear(model, w, b)
            params = make_params(name, graphdef, nnx.split(model, nnx.Param, ...)[1], fixed, data.norm, sub.images)
            ev = evaluate_drawings(policy, params, val[:, j:j + 1], cfg.shapes, run.readout.warm_score_noise, 1,
                                   run.seed)
            out.append(float(np.mean(list(ev["noise_sweep"].values()))))
        return out

    folds: dict[float, list[float]] = {lam: [] for lam in grid}
    for j in range(val.shape[1]):
        t, kept = time.time(), f"inner_fold{j}" in memo
        for lam, score in zip(grid, memo(f"inner_fold{j}", lambda: inner_fold(j))):
            folds[lam].append(score)
        log(f"ridge selection: inner fold {j + 1}/{val.shape[1]} ({'kept' if kept else f'{time.time() - t:.0f} s'}): "
            + ", ".join(f"{lam:g} {folds[lam][-1]:.2f}" for lam in grid))
    scores = {lam: float(np.mean(v)) for lam, v in folds.items()}
    best = min(grid, key=lambda lam: (scores[lam], grid.index(lam)))
    return best, {"ridge": best, "score": scores[best], "selection": "inner_folds", "grid": list(grid),
                  "by_ridge": {str(lam): {"score": scores[lam], "inner_fold_frechet": folds[lam]} for lam in grid}}
