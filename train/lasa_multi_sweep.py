"""Every multi-task run behind docs/results_multitask.md, one after another, resumably.

    python -m train.lasa_multi_sweep --runs DIR [--part paper|all|both] [--seeds 0,1,2] [--steps N]

Runs ``DIR/<shapes>_<model>_s<seed>`` with :func:`train.lasa_multi.train_and_evaluate`:
on the paper's list ESL and FF for every seed, ESN and FF + ensembling for the first; on
all 30 shapes ESL, FF, ESN and FF + ensembling for the first seed. The leave-one-demo-out
model is trained for the first seed only. FF + ensembling has FF's parameters (ensembling
changes only the rollout), so its folder starts from a copy of the FF checkpoints of the
same seed instead of training the same network twice. A finished run (``metrics.json``
present) is skipped.
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import traceback

from esl_mjx.run.cli import run_cli, writable_dir
from train.lasa_multi import default_config, train_and_evaluate

__all__ = ["plan", "run_plan", "main"]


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


def run_plan(runs: pathlib.Path, part: str, seeds: list[int], steps: int | None = None, log=print) -> None:
    """Runs every planned run not finished yet; a failed run is logged, the rest still run."""
    failed = []
    for shapes, model, seed in plan(part, seeds):
        workdir = runs / f"{shapes}_{model}_s{seed}"
        if (workdir / "metrics.json").is_file():
            continue
        if model == "ff_ens":  # same network as FF: start from its checkpoints
            src = runs / f"{shapes}_ff_s{seed}"
            for name in ("ckpt", "ckpt_heldout"):
                if (src / name).is_dir() and not (workdir / name).exists():
                    shutil.copytree(src / name, workdir / name)
        extra = {} if steps is None else {"steps": steps}
        cfg = default_config(model, shapes, seed, heldout=seed == seeds[0], **extra)
        log(f"== {workdir.name}")
        try:
            train_and_evaluate(cfg, workdir, log)
        except Exception as e:  # noqa: BLE001 - keep the other runs; re-raised below
            log(f"!! {workdir.name} failed: {traceback.format_exc()}")
            failed.append((workdir.name, e))
    if failed:
        raise RuntimeError(f"{len(failed)} run(s) failed: {[name for name, _ in failed]}") from failed[0][1]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m train.lasa_multi_sweep", description=__doc__.splitlines()[0])
    p.add_argument("--runs", required=True)
    p.add_argument("--part", default="both", choices=("paper", "all", "both"))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=None)
    a = p.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    run_plan(writable_dir(a.runs, "--runs"), a.part, seeds, a.steps)


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
