"""Choosing a ridge penalty λ without the scored demos: leave-one-out inside the training demos.

For each candidate λ and each training demo j, the readout is fitted on the other training
demos' windows and the policy draws demo j closed loop from j's start; λ's score is the mean
Fréchet over j (optionally also under feedback noise). The best λ is refitted on every training
demo. The scored demos of a held-out run never enter: this is the nested selection the
held-out protocol needs (``selection="inner_folds"``). ``selection="training_demos"`` scores
each fit on the demos it was fitted on (the paper-protocol habit, kept for comparison).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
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


def select_ridge(cfg: RunConfig, fit: Callable[[RunConfig, jnp.ndarray], Any], windows: Callable[[np.ndarray], Any],
                 policy, params, train_pos: np.ndarray, dt: float, selection: str) -> tuple[float, Any, dict]:
    """``(λ, trainable state fitted on every training demo at λ, record)``.

    ``fit(cfg_at_λ, windows) -> trainable`` fits one readout; ``windows(pos)`` makes the training
    windows of demos ``pos`` (D, T, 2) in dataset units. The record holds every λ's score and,
    for ``"inner_folds"``, its Fréchet on each inner fold.
    """
    if selection not in SELECTIONS:
        raise InvalidConfigError(f"ridge_selection={selection!r}: valid: {', '.join(SELECTIONS)}")
    ridges = cfg.readout.warm_ridges or (cfg.readout.ridge,)
    if len(ridges) == 1:  # nothing to choose
        return ridges[0], fit(_at_ridge(cfg, ridges[0]), windows(train_pos)), {"ridge": ridges[0], "selection": "fixed"}
    by_ridge: dict[str, dict[str, Any]] = {}
    best = None
    all_windows = windows(train_pos)
    for lam in ridges:
        c = _at_ridge(cfg, lam)
        if selection == "inner_folds":
            folds = []
            for j in range(train_pos.shape[0]):
                rest = np.delete(train_pos, j, axis=0)
                folds.append(_score(policy, params, fit(c, windows(rest)), train_pos[j:j + 1], dt, c)[0])
            score, rec = float(np.mean(folds)), {"inner_fold_frechet": folds}
            trainable = None
        else:
            trainable = fit(c, all_windows)
            score, rec = _score(policy, params, trainable, train_pos, dt, c)
        by_ridge[str(lam)] = {"score": score, **rec}
        if best is None or score < best[0]:
            best = (score, lam, trainable)
    score, lam, trainable = best
    if trainable is None:  # inner folds only scored: refit the chosen λ on every training demo
        trainable = fit(_at_ridge(cfg, lam), all_windows)
    return lam, trainable, {"ridge": lam, "score": score, "selection": selection, "by_ridge": by_ridge}
