"""Choosing a ridge penalty λ without the scored demos: leave-one-out inside the training demos.

For each candidate λ and each training demo j, the readout is fitted on the other training
demos' windows and the policy draws demo j closed loop from j's start; λ's score is the mean
Fréchet over j (optionally also under feedback noise). The best λ is refitted on every training
demo. The scored demos of a held-out run never enter: this is the nested selection the
held-out protocol needs (``selection="inner_folds"``). ``selection="training_demos"`` scores
each fit on the demos it was fitted on (the paper-protocol habit, kept for comparison).

Every λ of a training set is fitted from one harvest of its states and one Gram matrix
(:func:`esl_mjx.models.esn.ridge_path`): the numbers of one fit per λ, for one fit's work per fold.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.evaluation import evaluate

__all__ = ["SELECTIONS", "select_ridge"]

SELECTIONS = ("training_demos", "inner_folds")


def _score(policy, params, trainable, demos, dt, cfg: RunConfig) -> tuple[float, dict[str, Any]]:
    """Mean Fréchet over ``cfg.readout.warm_score_noise`` (one noisy drawing per demo each), and the details."""
    r, _ = evaluate(policy, {**params, "trainable": trainable}, demos, dt, noise_scales=cfg.readout.warm_score_noise,
                    noise_repeats=1, latency_repeats=1, seed=cfg.seed)
    return float(np.mean(list(r["noise_sweep"].values()))), {"noise_sweep": r["noise_sweep"],
                                                              "frechet_mean": r["frechet_mean"]}


def _at_ridge(cfg: RunConfig, lam: float) -> RunConfig:
    return dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=lam))


def select_ridge(cfg: RunConfig, fit: Callable[[RunConfig, Any, tuple[float, ...]], list[Any]],
                 windows: Callable[[np.ndarray], Any], policy, params, train_pos: np.ndarray, dt: float,
                 selection: str) -> tuple[float, Any, dict]:
    """``(λ, trainable state fitted on every training demo at λ, record)``.

    ``fit(cfg, windows, lams) -> [trainable at each λ of lams]`` fits the readout on one set of windows
    at every λ (the other fields of ``cfg`` give the rest); ``windows(pos)`` makes the training
    windows of demos ``pos`` (D, T, 2) in dataset units. The record holds every λ's score and,
    for ``"inner_folds"``, its Fréchet on each inner fold. Equal scores: the first λ of the grid.
    """
    if selection not in SELECTIONS:
        raise InvalidConfigError(f"ridge_selection={selection!r}: valid: {', '.join(SELECTIONS)}")
    ridges = tuple(cfg.readout.warm_ridges or (cfg.readout.ridge,))
    all_windows = windows(train_pos)
    if len(ridges) == 1:  # nothing to choose
        return ridges[0], fit(_at_ridge(cfg, ridges[0]), all_windows, ridges)[0], {"ridge": ridges[0],
                                                                                   "selection": "fixed"}
    by_ridge: dict[str, dict[str, Any]] = {}
    if selection == "inner_folds":  # fit on the training demos but j at every λ, draw demo j
        folds: list[list[float]] = [[] for _ in ridges]  # [λ][j]
        for j in range(train_pos.shape[0]):
            fitted = fit(cfg, windows(np.delete(train_pos, j, axis=0)), ridges)
            for scores, lam, trainable in zip(folds, ridges, fitted):
                scores.append(_score(policy, params, trainable, train_pos[j:j + 1], dt, _at_ridge(cfg, lam))[0])
        for lam, scores in zip(ridges, folds):
            by_ridge[str(lam)] = {"score": float(np.mean(scores)), "inner_fold_frechet": scores}
        fits = None
    else:
        fits = dict(zip(ridges, fit(cfg, all_windows, ridges)))
        for lam in ridges:
            score, rec = _score(policy, params, fits[lam], train_pos, dt, _at_ridge(cfg, lam))
            by_ridge[str(lam)] = {"score": score, **rec}
    lam = ridges[0]
    for r in ridges[1:]:  # the lowest score, the first of equals
        if by_ridge[str(r)]["score"] < by_ridge[str(lam)]["score"]:
            lam = r
    # inner folds only scored: refit the chosen λ on every training demo
    trainable = fits[lam] if fits is not None else fit(_at_ridge(cfg, lam), all_windows, (lam,))[0]
    return lam, trainable, {"ridge": lam, "score": by_ridge[str(lam)]["score"], "selection": selection,
                            "by_ridge": by_ridge}
