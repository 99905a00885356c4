"""The table of :mod:`esl_mjx.multitask.score_sensitivity` records (``eval.score_sensitivity --show``)."""

from __future__ import annotations

import numpy as np

from esl_mjx.report.multitask_table import markdown_table

__all__ = ["HEADER", "sensitivity_table"]

HEADER = ["run", "fold", "validation demo", "warm start (twice)", "ε", "draws", "mean abs. change", "range"]


def sensitivity_table(records: list[dict]) -> str:
    """One Markdown row per (record, ε): the warm start's score and the relative changes.

    >>> print(sensitivity_table([{"run": "r", "fold": 0, "validation_demo": 5, "warm_start": [2.0, 2.0],
    ...                           "eps": {"0.001": [2.2, 1.9]}}]))
    | run | fold | validation demo | warm start (twice) | ε | draws | mean abs. change | range |
    |---|---|---|---|---|---|---|---|
    | r | 0 | 5 | 2.000, 2.000 | 0.001 | 2 | 7.5% | -5.0% .. +10.0% |
    """
    rows = []
    for r in records:
        s0 = r["warm_start"][0]
        for e, xs in r["eps"].items():
            ch = np.asarray(xs) / s0 - 1
            rows.append([r["run"], str(r["fold"]), str(r["validation_demo"]), f"{s0:.3f}, {r['warm_start'][1]:.3f}",
                         e, str(len(xs)), f"{100 * np.abs(ch).mean():.1f}%",
                         f"{100 * ch.min():+.1f}% .. {100 * ch.max():+.1f}%"])
    return markdown_table(HEADER, rows)
