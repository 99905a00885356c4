"""Run named recipes over shapes, folds and seeds, one resumable run each, and gather their metrics.

    python -m train.sweep --variants esl,ff --shapes S,C,L --protocol heldout --folds 0,3,6 \\
        --seeds 0 --workdir DIR [--jobs N] [--steps N] [--light-eval]

``--folds rotate`` scores one fold per shape, the i-th shape of ``lasa.SHAPES`` on fold i mod 7 (whichever
shapes are asked for), so that a table over many shapes touches every fold at a seventh of the cost. ``--shapes all`` is the 30 LASA shapes (``paper``: the paper's letters). ``--light-eval`` scores the clean drawing, start perturbation and
convergence only (no feedback-noise sweep, one latency repeat): the same ``frechet_mean``, in about
half the time, for tables of many shapes.

Runs go to ``DIR/<variant>/<shape>/fold<k>_seed<s>`` (``all`` for every fold of a held-out run,
``train`` for the paper's protocol); ``DIR/summary.json`` gathers them (:mod:`esl_mjx.learn.sweep`).
"""

from __future__ import annotations

import dataclasses
import sys

from esl_mjx.data import lasa
from esl_mjx.learn.protocol import N_DEMOS
from esl_mjx.learn.sweep import run_sweep
from esl_mjx.run.cli import parse_ints, parser, run_cli, writable_dir
from train.configs.variants import variant

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("train.sweep", __doc__)
    p.add_argument("--variants", required=True, help="comma-separated names of train/configs/variants.py")
    p.add_argument("--shapes", default="S,C,L")
    p.add_argument("--protocol", default="heldout", help="train or heldout")
    p.add_argument("--folds", default="",
                   help="held-out folds, comma-separated, or 'rotate' (the i-th LASA shape: fold i mod 7; default: all 7 in one run)")
    p.add_argument("--seeds", default="0")
    p.add_argument("--steps", type=int, default=None, help="override every run's gradient steps")
    p.add_argument("--light-eval", action="store_true", help="no noise sweep, one latency repeat")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--workdir", required=True)
    a = p.parse_args(argv)
    rotate = a.folds.strip() == "rotate"
    folds = [None] if rotate or not a.folds else parse_ints(a.folds, "--folds")
    shapes = lasa.resolve_shapes(a.shapes.strip())
    runs = {}
    for shape in shapes:  # shape-major: a sweep cut short still has every variant of its first shapes
        for seed in parse_ints(a.seeds, "--seeds"):
            for fold in [None] if a.protocol != "heldout" else [lasa.SHAPES.index(shape) % N_DEMOS] if rotate else folds:
                for name in [v.strip() for v in a.variants.split(",") if v.strip()]:
                    cfg = dataclasses.replace(variant(name, shape, seed), protocol=a.protocol, fold=fold)
                    if a.light_eval:
                        cfg = dataclasses.replace(cfg, evaluation=dataclasses.replace(
                            cfg.evaluation, noise_scales=(0.0,), noise_repeats=1, latency_repeats=1))
                    if a.steps is not None:
                        cfg = dataclasses.replace(cfg, optimiser=dataclasses.replace(cfg.optimiser, steps=a.steps))
                    tag = "train" if a.protocol == "train" else "all" if fold is None else f"fold{fold}"
                    runs[f"{name}/{shape}/{tag}_seed{seed}"] = cfg  # validated above, before any compute
    out = run_sweep(runs, writable_dir(a.workdir, "--workdir"), jobs=a.jobs)
    print(f"{len(out)} of {len(runs)} runs in {a.workdir}/summary.json")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
