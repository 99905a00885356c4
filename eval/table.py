"""Table 1 of the paper (S, C, L x models: Fréchet, latency) from run directories, plus plots.

    python -m eval.table --runs runs/* [--out docs/figures] [--per-shape]

Groups ``metrics.json`` by (model, shape), prints mean ± std over seeds beside the paper's
numbers (``--per-shape``: one row per shape found, any number of shapes, with a mean row and
how often each model is the best), and writes overlay (demo vs prediction, area between), noise-robustness, jerk and
DTW-velocity PNGs into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from collections import defaultdict

import numpy as np

__all__ = ["PAPER", "collect", "format_table", "format_per_shape", "main"]

# Paper, Table 1: (Fréchet, latency ms) per model and shape.
PAPER = {
    "esl": {"Sshape": (2.385, 3.75), "CShape": (1.70, 3.65), "LShape": (1.69, 3.63)},
    "esn": {"Sshape": (4.08, 4.02), "CShape": (3.28, 3.4), "LShape": (1.73, 3.18)},
    "ff": {"Sshape": (3.70, 3.4), "CShape": (3.20, 3.68), "LShape": (2.68, 3.81)},
    "ff_ens": {"Sshape": (5.02, 7.21), "CShape": (2.92, 7.02), "LShape": (2.40, 7.06)},
}
NAMES = {"esl": "Ours (ESL)", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ensemble"}


def collect(run_dirs) -> dict[tuple[str, str], list[dict]]:
    runs = defaultdict(list)
    for d in run_dirs:
        p = pathlib.Path(d) / "metrics.json"
        if p.is_file():
            m = json.loads(p.read_text())
            runs[(m["model"], m["shape"])].append({**m, "_dir": str(d)})
    return runs


def _ms(vals):
    return f"{np.mean(vals):.2f} ± {np.std(vals):.2f}" if len(vals) > 1 else f"{vals[0]:.2f}"


def format_table(runs, shapes=("Sshape", "CShape", "LShape")) -> str:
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


def format_per_shape(runs) -> str:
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


def plot(runs, out: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from esl_mjx.run.atomic_write import atomic_path

    out.mkdir(parents=True, exist_ok=True)
    written = []
    shapes = sorted({s for _, s in runs})
    for shape in shapes:
        models = [m for m in NAMES if (m, shape) in runs]
        fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 4), squeeze=False)
        for ax, model in zip(axes[0], models):
            r = np.load(pathlib.Path(runs[(model, shape)][0]["_dir"]) / "rollouts.npz")
            demo, pred = r["demo"][0], r["pred"][0]
            n = min(len(demo), len(pred))
            ax.fill(np.concatenate([demo[:n, 0], pred[:n][::-1, 0]]), np.concatenate([demo[:n, 1], pred[:n][::-1, 1]]),
                    alpha=0.25, color="tab:orange", label="area between")
            ax.plot(demo[:, 0], demo[:, 1], "k", label="demo")
            ax.plot(pred[:, 0], pred[:, 1], "tab:blue", label="prediction")
            ax.set_title(f"{NAMES[model]} {shape}")
            ax.set_aspect("equal")
        axes[0][0].legend(fontsize=7)
        written.append(_save(fig, out / f"overlay_{shape}.png", atomic_path))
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
        written.append(_save(fig, out / f"robustness_{shape}.png", atomic_path))
    return written


def _save(fig, path, atomic_path):
    import matplotlib.pyplot as plt
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.table")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out", default="docs/figures")
    p.add_argument("--per-shape", action="store_true", help="one row per shape (e.g. all 30) instead of Table 1")
    args = p.parse_args(argv)
    runs = collect(args.runs)
    if not runs:
        print(f"error: no metrics.json under any of {args.runs}", file=sys.stderr)
        return 2
    print(format_per_shape(runs) if args.per_shape else format_table(runs))
    if args.per_shape:
        return 0
    for f in plot(runs, pathlib.Path(args.out)):
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
