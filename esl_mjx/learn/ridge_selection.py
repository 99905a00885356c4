"""Choosing a ridge penalty λ without the scored demos: leave-one-out inside the training demos.

For each candidate λ and each training demo j, the readout is fitted on the other training
demos' windows and the policy draws demo j closed loop from j's start; λ's score is the mean
Fréchet over j (optionally also under feedback noise). The best λ is refitted on every training
demo. The scored demos of a held-out run never enter: this is the nested selection the
held-out protocol needs (``selection="inner_folds"``). ``selection="training_demos"`` scores
each fit on the demos it was fitted on (the paper-protocol habit, kept for comparison).

With ``readout.warm_noises`` the std σ of the fit's noisy copies (``data.input_noise``, or with
``readout.warm_noise_field="extra_noise"`` a second set beside them) is chosen with λ: every (σ, λ)
is a candidate, ties to the first in (σ, λ) order. With ``readout.ridge_rule="recovery"`` a
candidate's score is the rule J of docs/recovery.md: each scored drawing is also pushed by r
(:data:`RECOVERY`, dataset units) after queries q ∈ ``after`` in ``n_angles`` directions
(:mod:`esl_mjx.learn.push`), ρ_q is the median ρ_tail over the scored demos and directions, and

    J = F + κ · max(0, max_q ρ_q − ρ̄),

F the mean Fréchet above: ρ above the bar ρ̄ costs κ units of Fréchet per unit.

Every λ of a training set is fitted from one harvest of its states and one Gram matrix
(:func:`esl_mjx.models.esn.ridge_path`): the numbers of one fit per λ, for one fit's work per fold.

>>> recovery_score(3.0, {5: 0.1, 10: 0.15}), round(recovery_score(3.0, {5: 0.5, 10: 0.3}), 9)
(3.0, 6.0)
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
from esl_mjx.learn.protocol import start_offsets
from esl_mjx.learn.push import check_push, push_drawer, tail_ratio
from esl_mjx.learn.rollout import n_queries

__all__ = ["SELECTIONS", "RECOVERY", "recovery_score", "push_tails", "select_ridge"]

SELECTIONS = ("training_demos", "inner_folds")
# The rule J's pushes and weights (docs/recovery.md, registered with the recovery study's recipes).
RECOVERY = dict(radius=5.0, after=(5, 10), n_angles=8, bar=0.2, kappa=10.0)


def recovery_score(frechet_mean: float, rho: dict[int, float], bar: float = RECOVERY["bar"],
                   kappa: float = RECOVERY["kappa"]) -> float:
    """``J = F + κ · max(0, max_q ρ_q − ρ̄)`` (module docstring) from the mean Fréchet and ``{q: ρ_q}``."""
    return frechet_mean + kappa * max(0.0, max(rho.values()) - bar)


def push_tails(policy, params, demos: np.ndarray, radius: float = RECOVERY["radius"], after=RECOVERY["after"],
               n_angles: int = RECOVERY["n_angles"]) -> dict[int, list[float]]:
    """``{q: ρ_tail of every demo × direction}`` of the drawings of ``demos`` (D, T, 2) from their starts,
    pushed by ``radius`` after query ``q`` (:func:`esl_mjx.learn.push.pushed_rollout`), against the unpushed."""
    demos = jnp.asarray(demos, jnp.float32)
    queries = n_queries(demos.shape[-2], policy.stride)
    check_push((radius,), after, queries)
    draw, starts = push_drawer(policy, queries), demos[:, 0]
    base = draw(params, starts, 0, jnp.zeros_like(starts))
    return {q: [float(v) for o in start_offsets((radius,), n_angles)
                for v in tail_ratio(draw(params, starts, q, jnp.broadcast_to(jnp.asarray(o), starts.shape)), base, radius)]
            for q in after}


def _score(policy, params, trainable, demos, dt, cfg: RunConfig) -> tuple[float, dict[str, Any]]:
    """Mean Fréchet over ``cfg.readout.warm_score_noise`` (one noisy drawing per demo each), and the details."""
    r, _ = evaluate(policy, {**params, "trainable": trainable}, demos, dt, noise_scales=cfg.readout.warm_score_noise,
                    noise_repeats=1, latency_repeats=1, seed=cfg.seed)
    return float(np.mean(list(r["noise_sweep"].values()))), {"noise_sweep": r["noise_sweep"],
                                                              "frechet_mean": r["frechet_mean"]}


def _at_ridge(cfg: RunConfig, lam: float) -> RunConfig:
    return dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=lam))


def _at_noise(cfg: RunConfig, sigma: float) -> RunConfig:
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, **{cfg.readout.warm_noise_field: sigma}))


def select_ridge(cfg: RunConfig, fit: Callable[[RunConfig, Any, tuple[float, ...]], list[Any]],
                 windows: Callable[[np.ndarray], Any], policy, params, train_pos: np.ndarray, dt: float,
                 selection: str) -> tuple[float, Any, dict]:
    """``(λ, trainable state fitted on every training demo at λ, record)``.

    ``fit(cfg, windows, lams) -> [trainable at each λ of lams]`` fits the readout on one set of windows
    at every λ (the other fields of ``cfg`` give the rest, ``cfg.data.input_noise`` the noisy copies);
    ``windows(pos)`` makes the training windows of demos ``pos`` (D, T, 2) in dataset units. The record
    holds every λ's score and, for ``"inner_folds"``, its Fréchet on each inner fold; with the rule
    ``"recovery"`` also each λ's ``frechet_mean`` and ``rho_tail_q<q>``. With ``readout.warm_noises``:
    ``input_noise`` (the chosen σ, of the field ``warm_noise_field``), ``by_noise`` (``{σ: by_ridge}`` of every σ) and ``by_ridge`` of the
    chosen σ. Equal scores: the first (σ, λ) of the grids.
    """
    if selection not in SELECTIONS:
        raise InvalidConfigError(f"ridge_selection={selection!r}: valid: {', '.join(SELECTIONS)}")
    ridges = tuple(cfg.readout.warm_ridges or (cfg.readout.ridge,))
    noises = tuple(cfg.readout.warm_noises) or (getattr(cfg.data, cfg.readout.warm_noise_field),)
    all_windows = windows(train_pos)
    if len(ridges) == 1 and len(noises) == 1:  # nothing to choose
        c = _at_noise(cfg, noises[0])
        return ridges[0], fit(_at_ridge(c, ridges[0]), all_windows, ridges)[0], {"ridge": ridges[0],
                                                                                 "selection": "fixed"}
    scored = {sigma: _by_ridge(_at_noise(cfg, sigma), fit, windows, all_windows, policy, params, train_pos, dt,
                               selection, ridges) for sigma in noises}
    by_noise = {str(sigma): by_ridge for sigma, (by_ridge, _) in scored.items()}
    best = None  # (score, σ, λ): the lowest score, the first of equals
    for sigma in noises:
        for lam in ridges:
            score = by_noise[str(sigma)][str(lam)]["score"]
            if best is None or score < best[0]:
                best = (score, sigma, lam)
    score, sigma, lam = best
    fits = scored[sigma][1]  # training_demos: the fits are on every training demo already
    trainable = fits[lam] if fits is not None else fit(_at_ridge(_at_noise(cfg, sigma), lam), all_windows, (lam,))[0]
    record = {"ridge": lam, "score": score, "selection": selection, "by_ridge": by_noise[str(sigma)]}
    if cfg.readout.warm_noises:
        record.update(input_noise=sigma, by_noise=by_noise)
    if cfg.readout.ridge_rule == "recovery":
        record["rule"] = {"name": "recovery", **RECOVERY}
    return lam, trainable, record


def _by_ridge(cfg: RunConfig, fit, windows, all_windows, policy, params, train_pos, dt, selection, ridges
              ) -> tuple[dict[str, Any], dict[float, Any] | None]:
    """``({str(λ): {"score", ...}}, fits)`` of one σ (the noise fields of ``cfg.data``): ``fits`` (λ: trainable)
    for ``"training_demos"``, whose fits on ``all_windows`` are the final ones, else None."""
    recovery = cfg.readout.ridge_rule == "recovery"

    def scored(trainable, demos, lam) -> tuple[float, dict[str, Any]]:
        score, rec = _score(policy, params, trainable, demos, dt, _at_ridge(cfg, lam))
        if recovery:
            rec["tails"] = push_tails(policy, {**params, "trainable": trainable}, demos)
        return score, rec

    def summary(frechet: float, tails: dict[int, list[float]]) -> dict[str, Any]:
        rho = {q: float(np.median(v)) for q, v in tails.items()}
        out = {"score": recovery_score(frechet, rho) if recovery else frechet}
        if recovery:
            out.update(frechet_mean=frechet, **{f"rho_tail_q{q}": v for q, v in rho.items()})
        return out

    by_ridge: dict[str, Any] = {}
    fits = None
    if selection == "inner_folds":  # fit on the training demos but j at every λ, draw demo j
        folds = [[] for _ in ridges]  # [λ][j]: (score, details)
        for j in range(train_pos.shape[0]):
            fitted = fit(cfg, windows(np.delete(train_pos, j, axis=0)), ridges)
            for scores, lam, trainable in zip(folds, ridges, fitted):
                scores.append(scored(trainable, train_pos[j:j + 1], lam))
        for lam, scores in zip(ridges, folds):
            tails = {q: [v for _, r in scores for v in r["tails"][q]] for q in RECOVERY["after"]} if recovery else {}
            fr = [s for s, _ in scores]
            by_ridge[str(lam)] = {**summary(float(np.mean(fr)), tails), "inner_fold_frechet": fr}
    else:
        fits = dict(zip(ridges, fit(cfg, all_windows, ridges)))
        for lam in ridges:
            score, rec = scored(fits[lam], train_pos, lam)
            by_ridge[str(lam)] = {**summary(score, rec.pop("tails", {})), **rec}
    return by_ridge, fits
