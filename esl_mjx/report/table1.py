"""Table 1 of the paper (S, C, L x models: Fréchet, latency) from single-task run directories, plus plots.

:func:`collect` groups every run's ``metrics.json`` by (model, shape); :func:`format_table` prints
mean ± std over seeds beside the paper's numbers, :func:`format_per_shape` one row per shape found
(any number of shapes) with the mean and median over shapes and how often each model is the best;
:func:`plot` draws, per shape, the overlay (demo vs prediction of each model's first run, the area
between) and the noise-robustness, jerk and DTW-velocity panels. :func:`table1_report` is all of it.

Every run file is read through :mod:`esl_mjx.run.run_dir` before anything is written: a cut or
damaged ``metrics.json`` or ``rollouts.npz`` is a :class:`~esl_mjx.errors.RunFileError` naming it.

>>> import json, pathlib, tempfile
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "metrics.json").write_text(json.dumps(dict(model="esl", shape="Sshape", seed=0,
...     frechet_mean=1.5, latency_ms=2.0, device="cpu")))
>>> next(ln for ln in format_table(collect([d])).splitlines() if "ESL" in ln)[:45]
'| Ours (ESL) | 1.50 (2.385) | 2.00 (3.75) | -'
"""

from __future__ import annotations

import os
import pathlib
from collections import defaultdict
from collections.abc import Iterable

import numpy as np

from esl_mjx.errors import InvalidConfigError, RunFileError
from esl_mjx.run.run_dir import METRICS, ROLLOUTS, read_json, read_npz

__all__ = ["PAPER", "NAMES", "SHAPES", "collect", "format_table", "format_per_shape", "read_rollouts", "plot",
           "table1_report"]

# Paper, Table 1: (Fréchet, latency ms) per model and shape.
PAPER = {
    "esl": {"Sshape": (2.385, 3.75), "CShape": (1.70, 3.65), "LShape": (1.69, 3.63)},
    "esn": {"Sshape": (4.08, 4.02), "CShape": (3.28, 3.4), "LShape": (1.73, 3.18)},
    "ff": {"Sshape": (3.70, 3.4), "CShape": (3.20, 3.68), "LShape": (2.68, 3.81)},
    "ff_ens": {"Sshape": (5.02, 7.21), "CShape": (2.92, 7.02), "LShape": (2.40, 7.06)},
}
NAMES = {"esl": "Ours (ESL)", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ensemble"}
SHAPES = ("Sshape", "CShape", "LShape")
_TABLE_KEYS = ("model", "shape", "seed", "frechet_mean", "latency_ms", "device")
_PLOT_KEYS = ("noise_sweep", "jerk_mean", "dtw_velocity_mean")

Runs = dict[tuple[str, str], list[dict]]  # (model, shape) -> metrics of each seed's run, with "_dir"


def collect(run_dirs: Iterable[str | os.PathLike]) -> Runs:
    """``metrics.json`` of every folder that has one, grouped by (model, shape); a folder without
    one (a run still training) is skipped, a damaged one or one lacking a table key is refused."""
    runs = defaultdict(list)
    for d in run_dirs:
        p = pathlib.Path(d) / METRICS
        if p.is_file():
            m = read_json(p)
            missing = [k for k in _TABLE_KEYS if k not in m]
            if missing:
                raise RunFileError(f"{p} lacks {missing}: not the metrics of a single-task run")
            runs[(m["model"], m["shape"])].append({**m, "_dir": str(d)})
    return runs


def _ms(vals) -> str:
    return f"{np.mean(vals):.2f} ± {np.std(vals):.2f}" if len(vals) > 1 else f"{vals[0]:.2f}"


def format_table(runs: Runs, shapes: tuple[str, ...] = SHAPES) -> str:
    """Table 1's layout: a row per model, Fréchet and latency (mean ± std over seeds) per shape,
    the paper's value in brackets, then the latency device(s)."""
    head = "| model | " + " | ".join(f"{s} Fréchet (paper) | {s} latency ms (paper)" for s in shapes) + " | seeds |"
    lines = [head, "|" + "---|" * (2 * len(shapes) + 2)]
    for model in NAMES:
        cells, seeds = [], set()
        for s in shapes:
            rs = runs.get((model, s), [])
            seeds |= {r["seed"] for r in rs}
            pf, pl = PAPER.get(model, {}).get(s, (float("nan"),) * 2)
            fr = _ms([r["frechet_mean"] for r in rs]) if rs else "-"
            la = _ms([r["latency_ms"] for r in rs]) if rs else "-"
            cells += [f"{fr} ({pf})", f"{la} ({pl})"]
        lines.append(f"| {NAMES[model]} | " + " | ".join(cells) + f" | {len(seeds)} |")
    devices = sorted({r["device"] for rs in runs.values() for r in rs})
    return "\n".join(lines) + f"\n\nLatency device: {', '.join(devices) or '-'}; paper's hardware unknown."


def format_per_shape(runs: Runs) -> str:
    """Rows: every shape with runs; columns: each model's Fréchet (mean ± std over seeds)."""
    shapes = sorted({s for _, s in runs})
    models = [m for m in NAMES if any((m, s) in runs for s in shapes)]
    lines = ["| shape | " + " | ".join(f"{NAMES[m]} Fréchet" for m in models) + " | seeds |",
             "|" + "---|" * (len(models) + 2)]
    means = {m: [] for m in models}
    wins = {m: 0 for m in models}
    for s in shapes:
        row, seeds, best = [], set(), None
        for m in models:
            rs = runs.get((m, s), [])
            seeds |= {r["seed"] for r in rs}
            if not rs:
                row.append("-")
                continue
            v = [r["frechet_mean"] for r in rs]
            means[m].append(float(np.mean(v)))
            row.append(_ms(v))
            if best is None or np.mean(v) < best[1]:
                best = (m, float(np.mean(v)))
        if best is not None:
            wins[best[0]] += 1
        lines.append(f"| {s} | " + " | ".join(row) + f" | {len(seeds)} |")
    lines.append("| **mean over shapes** | " + " | ".join(
        f"{np.mean(means[m]):.2f} ({len(means[m])} shapes)" if means[m] else "-" for m in models) + " | |")
    lines.append("| **median over shapes** | " + " | ".join(
        f"{np.median(means[m]):.2f}" if means[m] else "-" for m in models) + " | |")
    lines.append("| **best on (shapes)** | " + " | ".join(str(wins[m]) for m in models) + " | |")
    return "\n".join(lines)


def read_rollouts(runs: Runs) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """(demo (T, 2), prediction (T', 2)) of demo 0 of each group's first run, from its ``rollouts.npz``;
    also checks that every run has the keys the plots read."""
    for rs in runs.values():
        for r in rs:
            missing = [k for k in _PLOT_KEYS if k not in r]
            if missing:
                raise RunFileError(f"{pathlib.Path(r['_dir']) / METRICS} lacks {missing}, which the plots need")
    out = {}
    for key, rs in runs.items():
        z = read_npz(pathlib.Path(rs[0]["_dir"]) / ROLLOUTS, keys=("demo", "pred"))
        out[key] = (z["demo"][0], z["pred"][0])
    return out


def plot(runs: Runs, out: pathlib.Path, rollouts=None) -> list[pathlib.Path]:
    """Writes ``overlay_<shape>.png`` and ``robustness_<shape>.png`` per shape into ``out`` (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rollouts = read_rollouts(runs) if rollouts is None else rollouts
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for shape in sorted({s for _, s in runs}):
        models = [m for m in NAMES if (m, shape) in runs]
        fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 4), squeeze=False)
        for ax, model in zip(axes[0], models):
            demo, pred = rollouts[(model, shape)]
            n = min(len(demo), len(pred))
            ax.fill(np.concatenate([demo[:n, 0], pred[:n][::-1, 0]]), np.concatenate([demo[:n, 1], pred[:n][::-1, 1]]),
                    alpha=0.25, color="tab:orange", label="area between")
            ax.plot(demo[:, 0], demo[:, 1], "k", label="demo")
            ax.plot(pred[:, 0], pred[:, 1], "tab:blue", label="prediction")
            ax.set_title(f"{NAMES[model]} {shape}")
            ax.set_aspect("equal")
        axes[0][0].legend(fontsize=7)
        written.append(_save(fig, out / f"overlay_{shape}.png"))
        fig, ax = plt.subplots(1, 3, figsize=(14, 4))
        for model in models:
            rs = runs[(model, shape)]
            scales = sorted(float(k) for k in rs[0]["noise_sweep"])
            ax[0].plot(scales, [np.mean([r["noise_sweep"][str(s)] for r in rs]) for s in scales], "o-", label=NAMES[model])
        ax[0].set(xlabel="noise scale (dataset units)", ylabel="Fréchet", title=f"noise robustness {shape}", yscale="log")
        ax[0].legend(fontsize=7)
        ax[1].boxplot([[r["jerk_mean"] for r in runs[(m, shape)]] for m in models], tick_labels=[NAMES[m] for m in models])
        ax[1].set(yscale="log", title="mean squared jerk")
        ax[2].bar([NAMES[m] for m in models], [np.mean([r["dtw_velocity_mean"] for r in runs[(m, shape)]]) for m in models])
        ax[2].set(title="DTW distance of velocity profiles")
        written.append(_save(fig, out / f"robustness_{shape}.png"))
    return written


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    import matplotlib.pyplot as plt

    from esl_mjx.run.atomic_write import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def table1_report(run_dirs: list[str], out: str | os.PathLike | None, per_shape: bool = False
                  ) -> tuple[str, list[pathlib.Path]]:  # fmt: skip
    """The table (Table 1, or one row per shape) of ``run_dirs`` and the plots written into ``out``
    (none with ``per_shape`` or ``out=None``). Every file is read before the first one is written."""
    runs = collect(run_dirs)
    if not runs:
        raise InvalidConfigError(f"no metrics.json under any of {run_dirs}")
    text = format_per_shape(runs) if per_shape else format_table(runs)
    if per_shape or out is None:
        return text, []
    return text, plot(runs, pathlib.Path(out), read_rollouts(runs))
