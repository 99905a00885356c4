"""The drawing of each model's worst held-out fold beside its demo: where each one fails.

Reads held-out single-fold run directories (``metrics.json`` with ``protocol == "heldout"`` and a
``fold``; ``rollouts.npz`` with the scored demo's ``pred`` / ``demo``) and draws one panel per run,
a row per shape and a column per model, titled with the run's Fréchet.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Iterable
from typing import Any

from esl_mjx.errors import RunFileError
from esl_mjx.run.atomic_write import atomic_path
from esl_mjx.run.run_dir import METRICS, ROLLOUTS, read_json, read_npz

__all__ = ["read_fold_runs", "plot_worst_folds"]


def read_fold_runs(run_dirs: Iterable[str | os.PathLike]) -> list[dict[str, Any]]:
    """``[{"model", "shape", "fold", "seed", "frechet", "pred", "demo", "dir"}]`` of held-out fold runs;
    every file is read (and refused if damaged) before anything is drawn."""
    runs = []
    for d in map(pathlib.Path, run_dirs):
        m = read_json(d / METRICS)
        if m.get("protocol") != "heldout" or m.get("fold") is None:
            raise RunFileError(f"{d / METRICS} is not a single held-out fold (protocol {m.get('protocol')!r}, "
                               f"fold {m.get('fold')!r})")
        r = read_npz(d / ROLLOUTS, keys=("pred", "demo"))
        runs.append({"model": m["model"], "shape": m["shape"], "fold": m["fold"], "seed": m["seed"],
                     "frechet": m["frechet_mean"], "pred": r["pred"][0], "demo": r["demo"][0], "dir": str(d)})
    return runs


def plot_worst_folds(runs: list[dict[str, Any]], out: str | os.PathLike) -> pathlib.Path:
    """One PNG: rows = shapes, columns = models, each panel the held-out demo (grey) and the drawing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shapes = sorted({r["shape"] for r in runs})
    order = ("esl", "esn", "ff", "ff_ens")
    labels = sorted({r["model"] for r in runs}, key=lambda m: (order.index(m) if m in order else len(order), m))
    fig, axes = plt.subplots(len(shapes), len(labels), figsize=(3.2 * len(labels), 3.2 * len(shapes)), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    for r in runs:
        i, j = shapes.index(r["shape"]), labels.index(r["model"])
        ax = axes[i, j]
        ax.set_axis_on()
        ax.plot(*r["demo"].T, color="0.6", lw=3, label="held-out demo")
        ax.plot(*r["pred"].T, color="tab:red", lw=1.2, label="drawing")
        ax.plot(*r["demo"][0], "ko", ms=4)
        ax.set_title(f"{labels[j]} {r['shape']}: fold {r['fold']}, seed {r['seed']}\nFréchet {r['frechet']:.2f}", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    axes.flat[0].legend(fontsize=6)
    fig.tight_layout()
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out
