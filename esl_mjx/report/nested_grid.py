"""The nested grid search's outcome per fold and per shape, from ``train.grid --nested`` files.

Each file (one shape) holds, per outer fold, every grid point's inner leave-one-out score and its
held-out score (:mod:`esl_mjx.learn.nested_grid`). :func:`fixed_point_fold` replays the choice with
the reservoir values held at one point (the table's ``esl_cv``: S 0.95, α 0.75, s 2.0, λ still
chosen inside), so the nested choice and the fixed values are compared on the same fits.

>>> fold = {"fold": 0, "inner": {"1,1,1,1": 3.0, "1,1,1,10": 2.0, "2,1,1,1": 1.0},
...         "heldout": {"1,1,1,1": 4.0, "1,1,1,10": 5.0, "2,1,1,1": 6.0}}
>>> fixed_point_fold(fold, (1, 1, 1))
(10.0, 2.0, 5.0)
"""

from __future__ import annotations

import numpy as np

__all__ = ["ESL_CV_POINT", "fixed_point_fold", "fold_rows", "summary_rows"]

ESL_CV_POINT = (0.95, 0.75, 2.0)  # train/configs/esl.py's reservoir (the grid on all of S's demos)


def fixed_point_fold(fold: dict, point=ESL_CV_POINT) -> tuple[float, float, float]:
    """``(λ, inner score, held-out score)`` of the best λ by inner score with the reservoir at ``point``."""
    keys = [k for k in fold["inner"] if tuple(float(v) for v in k.split(",")[:3]) == tuple(map(float, point))]
    if not keys:
        raise KeyError(f"reservoir {point} is not in the grid of fold {fold['fold']}")
    best = min(keys, key=lambda k: (fold["inner"][k], k))
    return float(best.split(",")[3]), fold["inner"][best], fold["heldout"][best]


def fold_rows(data: dict) -> list[list[str]]:
    """One row per fold: the nested choice, its inner and held-out scores, and the fixed point's."""
    rows = []
    for f in data["folds"]:
        c = f["chosen"]
        lam, inner, held = fixed_point_fold(f)
        rows.append([data["shape"], str(data.get("seed", 0)), str(f["fold"]),
                     f"{c['spectral_radius']:g} / {c['leak']:g} / {c['input_scale']:g} / {c['ridge']:g}",
                     f"{f['chosen_inner']:.2f}", f"{f['chosen_heldout']:.2f}", f"{lam:g}", f"{inner:.2f}",
                     f"{held:.2f}"])
    return rows


def summary_rows(files: list[dict]) -> list[list[str]]:
    """Per file (a shape and seed): the fold means of both, the ratio, and on how many folds the nested choice is lower."""
    rows = []
    for d in files:
        nested = np.array([f["chosen_heldout"] for f in d["folds"]])
        fixed = np.array([fixed_point_fold(f)[2] for f in d["folds"]])
        rows.append([d["shape"], str(d.get("seed", 0)), str(len(nested)), f"{nested.mean():.2f}", f"{fixed.mean():.2f}",
                     f"{nested.mean() / fixed.mean():.2f}", f"{int((nested < fixed).sum())} of {len(nested)}"])
    return rows
