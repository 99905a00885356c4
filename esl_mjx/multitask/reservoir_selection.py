"""Choosing the reservoir values of a multi-task ridge fit with its λ, without the scored demos.

For each candidate ``(spectral_radius, leak, input_scale)`` of ``cfg.reservoir_grid`` the model is
built with those values (same seed: the same sparsity pattern and draws, rescaled) and its λ chosen by
inner leave-one-demo-out (:func:`esl_mjx.multitask.ridge_selection.select_ridge`). The candidate
whose chosen λ has the lowest inner score wins (the first of equals), so the pair (reservoir, λ) is
the argmin over the whole grid of the same inner-fold score:

    (S, α, k, λ)* = argmin  mean_j  Fréchet(draw_j(fit on the training demos but j, λ), demo_j)

The scored demos never enter. The paper's App. C values and the single-task ESL's
(``train/configs/esl.py``) are the default candidates (``train/configs/multitask.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.model import init_multitask
from esl_mjx.multitask.ridge_selection import select_ridge
from esl_mjx.run.stage_memo import StageMemo

__all__ = ["RESERVOIR_KEYS", "with_reservoir", "select_reservoir"]

RESERVOIR_KEYS = ("spectral_radius", "leak", "input_scale")


def with_reservoir(cfg: MultiTaskConfig, values: dict[str, float]) -> MultiTaskConfig:
    """``cfg`` with the reservoir ``values`` (keys :data:`RESERVOIR_KEYS`) and no grid left to choose."""
    run = dataclasses.replace(cfg.run, reservoir=dataclasses.replace(cfg.run.reservoir, **values))
    return dataclasses.replace(cfg, run=run, reservoir_grid=())


def select_reservoir(cfg: MultiTaskConfig, data: mtt.MultiTaskData, log: Callable[[str], None] = print,
                     memo: StageMemo | None = None) -> tuple[dict[str, float], float, dict, dict]:
    """``(reservoir values, λ, λ record of that reservoir, reservoir record)`` over ``cfg.reservoir_grid``
    (module docstring). The reservoir record: ``{"selection": "inner_folds", "grid": [{values..., "ridge",
    "score"}, ...], "chosen": index}``. ``memo``: each candidate's finished inner folds (under
    ``reservoir<i>/``), read back instead of refitted."""
    rows, records, memo = [], [], memo or StageMemo()
    for i, triple in enumerate(cfg.reservoir_grid):
        values = dict(zip(RESERVOIR_KEYS, triple))
        log(f"reservoir selection: candidate {i + 1}/{len(cfg.reservoir_grid)} "
            + ", ".join(f"{k} {v:g}" for k, v in values.items()))
        c = with_reservoir(cfg, values)
        lam, rec = select_ridge(c, *init_multitask(c), data, log, memo.scope(f"reservoir{i}/"))
        rows.append({**values, "ridge": lam, "score": rec["score"]})
        records.append(rec)
    best = min(range(len(rows)), key=lambda i: (rows[i]["score"], i))
    chosen = {k: rows[best][k] for k in RESERVOIR_KEYS}
    log(f"reservoir selection: {', '.join(f'{k} {v:g}' for k, v in chosen.items())}, λ {rows[best]['ridge']:g} "
        f"(inner score {rows[best]['score']:.3f})")
    return chosen, rows[best]["ridge"], records[best], {"selection": "inner_folds", "grid": rows, "chosen": best}
