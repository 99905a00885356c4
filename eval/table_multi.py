"""The paper's Table 2 beside ours, the all-30 and held-out numbers, and overlay grids.

    python -m eval.table_multi --runs DIR [--out docs/results_multitask.md] [--figures docs/multitask]

Reads every ``DIR/<shapes>_<model>_s<seed>/metrics.json`` written by
:mod:`train.lasa_multi` (or :mod:`train.lasa_multi_sweep`), prints Table 2 and, with
``--out``, writes the Markdown report and one PNG overlay grid per (shape set, model):
each character's seven demos (grey) under the model's closed-loop drawings (colour).
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from esl_mjx.run import atomic_write
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import run_cli

__all__ = ["PAPER_TABLE2", "MODEL_NAMES", "load_runs", "summarise", "table2_rows", "format_table2",
           "print_table2", "overlay_grid", "write_report", "main"]

# Paper, Table 2: mean Fréchet and drawing latency (ms), multi-task setting.
PAPER_TABLE2: dict[str, tuple[float, float]] = {"esl": (4.19, 13.88), "esn": (10.52, 10.64),
                                                "ff": (4.62, 14.16), "ff_ens": (4.93, 25.7)}
MODEL_NAMES = {"esl": "ESL (ours)", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ensemble"}


def load_runs(runs: str | pathlib.Path) -> list[dict]:
    """Every finished run's metrics, with ``set`` ('paper' or 'all') and ``dir`` added."""
    runs = pathlib.Path(runs)
    if not runs.is_dir():
        raise InvalidConfigError(f"--runs {str(runs)!r} is not a folder")
    out = []
    for m in sorted(runs.glob("*/metrics.json")):
        d = json.loads(m.read_text())
        d["set"], d["dir"] = m.parent.name.split("_")[0], m.parent
        out.append(d)
    return out


def summarise(runs: list[dict], shape_set: str, model: str) -> dict | None:
    """Mean and std over seeds of one (set, model): Fréchet, held-out, latency, jerk, DTW."""
    rs = [r for r in runs if r["set"] == shape_set and r["model"] == model]
    if not rs:
        return None
    col = lambda k: np.array([r[k] for r in rs if r.get(k) is not None], float)  # noqa: E731
    f = col("frechet_mean")
    return {"n": len(rs), "seeds": [r["seed"] for r in rs], "frechet": f.mean(), "frechet_std": f.std(),
            "per_seed": f.tolist(), "heldout": col("heldout_frechet_mean"), "latency": col("latency_ms").mean(),
            "device": rs[0]["device"], "jerk": col("jerk_mean").mean(), "dtw": col("dtw_velocity_mean").mean(),
            "per_shape": {s: float(np.mean([r["per_shape"][s] for r in rs])) for s in rs[0]["per_shape"]},
            "train_s": col("train_seconds").mean(), "noise": rs[0]["noise_sweep"]}


def table2_rows(runs: list[dict], shape_set: str = "paper") -> list[list[str]]:
    """Rows: model, paper Fréchet, ours (mean ± std, seeds), held-out, paper latency, ours."""
    rows = []
    for model, (p_fr, p_lat) in PAPER_TABLE2.items():
        s = summarise(runs, shape_set, model)
        if s is None:
            rows.append([MODEL_NAMES[model], f"{p_fr:.2f}", "not run", "-", f"{p_lat:.2f}", "-"])
            continue
        held = f"{s['heldout'].mean():.2f}" if s["heldout"].size else "-"
        rows.append([MODEL_NAMES[model], f"{p_fr:.2f}", f"{s['frechet']:.2f} ± {s['frechet_std']:.2f} ({s['n']})",
                     held, f"{p_lat:.2f}", f"{s['latency']:.2f}"])
    return rows


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


TABLE2_HEADER = ["model", "paper Fréchet", "ours Fréchet (seeds)", "ours held-out demo", "paper latency (ms)",
                 "ours latency (ms)"]


def format_table2(runs: list[dict], shape_set: str = "paper") -> str:
    return _markdown(TABLE2_HEADER, table2_rows(runs, shape_set))


def print_table2(runs_dir: str | pathlib.Path = "runs/multi") -> None:
    """Prints Table 2 (paper list) and the all-30 version: the hook for ``python -m eval.table``."""
    runs = load_runs(runs_dir)
    print("Table 2 (multi-task, paper's 10 letters)\n" + format_table2(runs, "paper"))
    print("\nMulti-task, all 30 LASA shapes\n" + format_table2(runs, "all"))


def overlay_grid(path: pathlib.Path, run_dir: pathlib.Path, title: str, columns: int = 10) -> None:
    """One panel per character: demos in grey, the model's drawings in colour (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with np.load(run_dir / "rollouts.npz") as z:
        shapes = [k[len("pred_"):] for k in z.files if k.startswith("pred_")]
        cols = min(columns, len(shapes))
        rows = -(-len(shapes) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols, 1.7 * rows + 0.3), squeeze=False)
        for ax in axes.ravel():
            ax.axis("off")
        for ax, s in zip(axes.ravel(), shapes):
            for demo in z[f"demo_{s}"]:
                ax.plot(demo[:, 0], demo[:, 1], color="0.75", lw=1.5)
            for pred in z[f"pred_{s}"]:
                ax.plot(pred[:, 0], pred[:, 1], lw=0.7)
            ax.set_title(s, fontsize=7)
            ax.set_aspect("equal")
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        with atomic_write.atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=80)
        plt.close(fig)


def write_report(runs_dir: str | pathlib.Path, out: str | pathlib.Path, figures: str | pathlib.Path) -> str:
    """Writes the Markdown report and the overlay grids; returns the Markdown."""
    from eval.report_multi import render_report  # the prose lives beside the numbers' code

    runs, figures = load_runs(runs_dir), pathlib.Path(figures)
    for r in runs:
        overlay_grid(figures / f"overlay_{r['dir'].name}.png", r["dir"],
                     f"{MODEL_NAMES[r['model']]} — {r['set']} shapes, seed {r['seed']}")
    text = render_report(runs, figures, pathlib.Path(out).parent)
    atomic_write.write_text(out, text)
    return text


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.table_multi", description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/multi")
    p.add_argument("--out", default=None, help="write the Markdown report here (e.g. docs/results_multitask.md)")
    p.add_argument("--figures", default="docs/multitask", help="folder of the overlay PNGs")
    a = p.parse_args(argv)
    print_table2(a.runs)
    if a.out:
        write_report(a.runs, a.out, a.figures)
        print(f"wrote {a.out} and overlays under {a.figures}")


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
