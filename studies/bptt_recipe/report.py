"""The tables of the probes' records: :mod:`studies.bptt_recipe.step_probe` (``step-probe --show``) and
:mod:`studies.bptt_recipe.score_sensitivity` (``score-sensitivity --show``)."""

from __future__ import annotations

import numpy as np

from esl_mjx.report.multitask_table import markdown_table

__all__ = ["step_table", "SENSITIVITY_HEADER", "sensitivity_table"]

SENSITIVITY_HEADER = ["run", "fold", "validation demo", "warm start (twice)", "ε", "draws", "mean abs. change", "range"]


def step_table(records: list[dict]) -> str:
    """One Markdown row per (record, optimiser): the fixed-draw training loss after each listed update
    relative to the warm start's, the validation Fréchet before and after, and the moves.

    >>> print(step_table([{"run": "r", "fold": 0, "validation_demo": 5, "at": [1, 2],
    ...     "warm_start": {"loss": 2e-4, "val_frechet": 2.0},
    ...     "runs": {"adam:0.0001": {"loss": [9e-3, 4e-4], "val_frechet": 3.0, "mean_abs_move": 1e-4,
    ...                              "max_abs_move": 2e-4, "frozen_max_move": 0.0}}}]))
    | run | fold | optimiser | training loss ÷ warm start after updates 1, 2 | validation Fréchet: warm start → after | mean / max move per coordinate (frozen) |
    |---|---|---|---|---|---|
    | r | 0 | adam:0.0001 | 45 / 2 | 2.000 → 3.000 (+50.0%) | 1.0e-04 / 2.0e-04 (0) |
    """
    ats = {tuple(r["at"]) for r in records}
    at = ", ".join(map(str, ats.pop())) if len(ats) == 1 else "listed"
    header = ["run", "fold", "optimiser", f"training loss ÷ warm start after updates {at}",
              "validation Fréchet: warm start → after", "mean / max move per coordinate (frozen)"]
    rows = []
    for r in records:
        l0, s0 = r["warm_start"]["loss"], r["warm_start"]["val_frechet"]
        for spec, x in r["runs"].items():
            ratios = " / ".join(f"{v / l0:.4g}" for v in x["loss"])
            rows.append([r["run"], str(r["fold"]), spec, ratios,
                         f"{s0:.3f} → {x['val_frechet']:.3f} ({100 * (x['val_frechet'] / s0 - 1):+.1f}%)",
                         f"{x['mean_abs_move']:.1e} / {x['max_abs_move']:.1e} ({x['frozen_max_move']:.3g})"])
    return markdown_table(header, rows)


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
    return markdown_table(SENSITIVITY_HEADER, rows)
