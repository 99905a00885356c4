"""The held-out floor file's predictors as rows of the held-out tables (``eval.protocols --floor``,
``eval.table_multi --floor``).

The file (``docs/data/heldout_floor.json``, written by ``python -m studies.heldout_floor``) holds per
shape, per reference or predictor, ``{"per_fold": [one score per leave-one-out fold], "mean": m}``:
three references computed from the demos alone (``pair_mix_oracle``, ``nearest_other``,
``mean_of_others``) and the no-model predictors that, like every model, see only the held-out demo's
start: :data:`START_PREDICTORS` and :data:`INNER_PRIOR`, the one of them chosen per fold by
leave-one-out inside the training demos (:mod:`studies.heldout_floor.references` computes them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

# the no-model predictors (baselines, unlike the three references), defined with their math in learn
from esl_mjx.learn.start_predictors import INNER_PRIOR, START_PREDICTORS

__all__ = ["START_PREDICTORS", "INNER_PRIOR", "as_table_rows"]


def as_table_rows(refs: dict[str, dict[str, Any]], names=(*START_PREDICTORS, INNER_PRIOR)) -> dict[tuple[str, str], dict[str, Any]]:
    """Rows of :func:`esl_mjx.report.protocols.protocol_table` for the predictors ``names`` of
    ``refs`` (a floor file's ``{shape: {name: {"per_fold", "mean"}}}``), one seed of every fold: each is a held-out
    column of the per-shape table, beside the models.

    >>> rows = as_table_rows({"A": {"shifted_mean": {"per_fold": [1.0, 3.0], "mean": 2.0}}})
    >>> rows[("shifted_mean", "A")]["heldout"]["mean"], rows[("shifted_mean", "A")]["heldout_worst"]
    (2.0, (3.0, 1, 0))
    """
    rows = {}
    for shape, r in refs.items():
        for name in names:
            if name in r:
                folds = r[name]["per_fold"]
                k = int(np.argmax(folds))
                rows[(name, shape)] = {"heldout": {"mean": float(np.mean(folds))}, "heldout_worst": (float(folds[k]), k, 0),
                                       "folds_per_seed": len(folds)}
    return rows
