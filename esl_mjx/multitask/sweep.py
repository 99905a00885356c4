"""Every multi-task run behind docs/results/multitask.md, one after another, resumably.

On the paper's list ESL and FF for every seed, ESN and FF + ensembling for the first; on all
30 shapes ESL, FF, ESN and FF + ensembling for the first seed. The leave-one-demo-out model
is trained for the first seed only. FF + ensembling has FF's parameters (ensembling changes
only the rollout), so its folder starts from a copy of the FF checkpoints of the same seed
instead of training the same network twice. A finished run (``metrics.json`` present) is skipped.
``protocol="heldout"`` runs every planned model on the leave-one-out protocol instead (all 7 folds,
``runs/<shapes>_<model>_s<seed>_heldout``; the fold-6 ``heldout`` model is then not trained).

>>> plan("paper", [0, 1])
[('paper', 'esl', 0), ('paper', 'ff', 0), ('paper', 'esn', 0), ('paper', 'ff_ens', 0), ('paper', 'esl', 1), ('paper', 'ff', 1)]
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil
import traceback
from collections.abc import Callable

from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.multitask.run_dir import HELDOUT_CHECKPOINTS, OLD_CHECKPOINTS
from esl_mjx.run.run_dir import CHECKPOINTS, METRICS

__all__ = ["plan", "run_plan"]

# (model, shapes, seed, steps, heldout) -> the run's config: train.configs.multitask.default_config
ConfigFn = Callable[..., MultiTaskConfig]


def plan(part: str, seeds: list[int]) -> list[tuple[str, str, int]]:
    """(shapes, model, seed) in run order; FF before FF + ensembling of the same seed."""
    out = []
    for shapes in (["paper", "all"] if part == "both" else [part]):
        for seed in seeds:
            out += [(shapes, "esl", seed), (shapes, "ff", seed)]
            if seed == seeds[0]:
                out += [(shapes, "esn", seed), (shapes, "ff_ens", seed)]
            if shapes == "all":
                break  # one seed on all 30 shapes
    return out


def _copy_checkpoints(src: pathlib.Path, dst: pathlib.Path) -> None:
    """FF's checkpoints into an FF + ensembling folder (of every fold, for a held-out run)."""
    for name in (CHECKPOINTS, HELDOUT_CHECKPOINTS, *OLD_CHECKPOINTS.values()):
        if (src / name).is_dir() and not (dst / name).exists():
            shutil.copytree(src / name, dst / name)
    if (src / "folds").is_dir():
        for fold in sorted((src / "folds").iterdir()):
            _copy_checkpoints(fold, dst / "folds" / fold.name)


def run_plan(runs: pathlib.Path, part: str, seeds: list[int], make_config: ConfigFn, steps: int | None = None,
             log=print, protocol: str = "train") -> int:
    """Runs every planned run not finished yet into ``runs/<shapes>_<model>_s<seed>`` (``_heldout`` appended
    for that protocol); a failed run is logged and the rest still run, then the first failure is raised.
    Returns the number of runs made."""
    failed, made = [], 0
    suffix = "" if protocol == "train" else f"_{protocol}"
    for shapes, model, seed in plan(part, seeds):
        workdir = runs / f"{shapes}_{model}_s{seed}{suffix}"
        if (workdir / METRICS).is_file():
            continue
        if model == "ff_ens":  # same network as FF: start from its checkpoints
            _copy_checkpoints(runs / f"{shapes}_ff_s{seed}{suffix}", workdir)
        cfg = make_config(model, shapes, seed, steps, heldout=seed == seeds[0] and protocol == "train")
        if protocol != "train":
            cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, protocol=protocol))
        log(f"== {workdir.name}")
        try:
            train_and_evaluate(cfg, workdir, log)
            made += 1
        except Exception as e:  # noqa: BLE001 - keep the other runs; re-raised below
            log(f"!! {workdir.name} failed: {traceback.format_exc()}")
            failed.append((workdir.name, e))
    if failed:
        raise RuntimeError(f"{len(failed)} run(s) failed: {[name for name, _ in failed]}") from failed[0][1]
    return made
