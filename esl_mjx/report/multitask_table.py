"""The paper's Table 2 beside ours, the all-30 and held-out numbers, overlay grids, the Markdown report.

Reads every ``<runs>/<shapes>_<model>_s<seed>/metrics.json`` that
:func:`esl_mjx.multitask.pipeline.train_and_evaluate` writes: :func:`load_runs`, then
:func:`summarise` per (shape set, model), :func:`format_table2` (Table 2 layout),
:func:`table2_text` (the paper list and the all-30 list), :func:`overlay_grid` (each
character's seven demos in grey under the model's drawings) and :func:`write_report`
(``docs/results/multitask.md`` with its overlays); Table 2 on both protocols is
:mod:`esl_mjx.report.multitask_protocols`. Run files are read through
:mod:`esl_mjx.run.run_dir`: a cut or damaged one is a :class:`~esl_mjx.errors.RunFileError`.

>>> print(markdown_table(["a", "b"], [["1", "2"]]))
| a | b |
|---|---|
| 1 | 2 |
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run import atomic_write
from esl_mjx.run.run_dir import METRICS, ROLLOUTS, read_json, read_npz

__all__ = ["PAPER_TABLE2", "MODEL_NAMES", "TABLE2_HEADER", "load_runs", "summarise", "table2_rows",
           "markdown_table", "format_table2", "table2_text", "format_latency_table", "overlay_grid",
           "render_report", "write_report"]

# Paper, Table 2: mean Fréchet and drawing latency (ms), multi-task setting.
PAPER_TABLE2: dict[str, tuple[float, float]] = {"esl": (4.19, 13.88), "esn": (10.52, 10.64),
                                                "ff": (4.62, 14.16), "ff_ens": (4.93, 25.7)}
MODEL_NAMES = {"esl": "ESL (ours)", "esn": "ESN", "ff": "FF", "ff_ens": "FF + Ensemble"}
TABLE2_HEADER = ["model", "paper Fréchet", "ours Fréchet (seeds)", "ours held-out demo", "paper latency (ms)",
                 "ours latency (ms)"]


def load_runs(runs: str | os.PathLike) -> list[dict]:
    """Every finished run's metrics, with ``set`` ('paper' or 'all') and ``dir`` added."""
    runs = pathlib.Path(runs)
    if not runs.is_dir():
        raise InvalidConfigError(f"--runs {str(runs)!r} is not a folder")
    out = []
    for m in sorted(runs.glob(f"*/{METRICS}")):
        d = read_json(m)
        d["set"], d["dir"] = m.parent.name.split("_")[0], m.parent
        out.append(d)
    return out


def summarise(runs: list[dict], shape_set: str, model: str) -> dict | None:
    """Mean and std over seeds of one (set, model): Fréchet, held-out, latency, jerk, DTW."""
    rs = [r for r in runs if r["set"] == shape_set and r["model"] == model]
    if not rs:
        return None

    def col(k):
        return np.array([r[k] for r in rs if r.get(k) is not None], float)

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


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def format_table2(runs: list[dict], shape_set: str = "paper") -> str:
    return markdown_table(TABLE2_HEADER, table2_rows(runs, shape_set))


def table2_text(runs: list[dict]) -> str:
    """Table 2 on the paper's list, then the all-30 version (what ``eval.table_multi`` prints)."""
    return ("Table 2 (multi-task, paper's 10 letters)\n" + format_table2(runs, "paper")
            + "\n\nMulti-task, all 30 LASA shapes\n" + format_table2(runs, "all"))


def format_latency_table(device: str, latency: dict[str, dict[str, float]]) -> str:
    """The paper's latency beside ours: ``latency`` {model: {"median_ms", "min_ms"}}."""
    rows = [f"| {MODEL_NAMES[m]} | {PAPER_TABLE2[m][1]:.2f} | {r['median_ms']:.2f} | {r['min_ms']:.2f} |"
            for m, r in latency.items()]
    return "\n".join([f"device: {device}", "| model | paper (ms) | ours median (ms) | ours min (ms) |",
                      "|---|---|---|---|", *rows])


def overlay_grid(path: pathlib.Path, run_dir: pathlib.Path, title: str, columns: int = 10) -> None:
    """One panel per character: demos in grey, the model's drawings in colour (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = read_npz(run_dir / ROLLOUTS)
    shapes = [k[len("pred_"):] for k in z if k.startswith("pred_")]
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


_HEAD = """# Multi-task results (paper, Table 2): one model draws every character

Produced by one command (training, then this report):

    python -m train.lasa_multi_sweep --runs runs/multi && \\
        python -m eval.table_multi --runs runs/multi --out docs/results/multitask.md

**Setting.** The paper's Fig. 1 architecture (`esl_mjx/multitask/model.py`): pen position → MLP token;
64 × 64 Gaussian-splatted image of the character (`esl_mjx/data/character_image.py`) → ResNet token
(3 pre-activation residual stages 16/32/64, GroupNorm, global mean pool); the two tokens (+ a
learnt token-type embedding) → 2 pre-LN self-attention blocks (4 heads, d = 64) → concatenated →
Linear → added to `W_in u` → Echo State Layer (5000 nodes, p 0.01, dynamics ±0.5; spectral radius,
leak and input range chosen with the ridge λ by inner leave-one-demo-out between App. C's multi-task
values S 0.2, α 0.25, inputs ±0.1 and the single-task ESL's S 0.95, α 0.75, inputs ±2:
`esl_mjx/multitask/reservoir_selection.py`) → readout MLP (5000 → 48 → 96) → 48-point chunk.
FF and FF + Ensemble use the same conditioner and readout without the reservoir (ensembling:
ACT weights exp(−0.01 i), a query every 24 points). The **ESN** has no learnable input map, so
the task enters as a one-hot of the shape appended to the pen position (`W_in` is 5000 × (2 + S),
same input range) and the readout is ridge regression on teacher-forced states (reservoir and λ chosen
the same way).
Training: Alg. 1 with teacher forcing, all 7 demos of every shape per step (full batch), AdamW
wd 1e-4, clip 1.0, warmup-cosine 1e-7 → 1e-3 → 1e-5 over 10 + 2000 steps (App. C). Metrics:
every demo of every shape drawn closed-loop from its start point (21 chunks, 1009 points),
discrete Fréchet against that demo, in dataset units. **Held-out demo:** a second model is
trained on demos 1–6 of every shape and draws demo 7 from its start point (first seed only).
"""

_NOTES = """## Deviations and notes

- With App. C's reservoir, BPTT through it keeps the leak path and the tanh but stops the gradient
  through `W x(t−1)` (its Jacobian is ≈ αS = 0.05 of the leak's 0.75): the forward pass is exact and
  `tests/test_multitask.py` bounds the gradient's deviation. It removes the backward gather. With the
  single-task values (αS = 0.71) the gradient is the exact one (`esl_mjx.multitask.training.cuts_w_gradient`).
- The conditioner runs once per step outside the time loop (the image token once per shape;
  with teacher forcing the drive of every window in one batched call).
- FF + Ensemble has the FF network of the same seed (ensembling changes only the rollout), so
  the sweep reuses the FF checkpoints rather than training the identical network twice.
- An exploratory ESL run (paper list, seed 0) with Gaussian input noise of std 0.02 (model units)
  on every training input reached 6.61 (vs 8.48 without): closed-loop drift, not fitting, limits
  every learnt model here (training MSE 7e-4 ESL, 2.5e-4 FF). Not yet part of the sweep.
- Latency: one whole drawing of one character (image encoding + 21 queries, 42 for FF + Ensemble),
  median of 20 after compilation, on the device named in the table. The paper's hardware is unknown.
  On this workplace's 2-core CPU (shared, loaded), `python -m bench.latency_multi --repeats 10` gave
  median ESL 55.1, ESN 46.9, FF 10.6, FF + Ensemble 21.7 ms: the 5000-node sparse gather dominates.
"""


def _every_run(runs: list[dict]) -> str:
    rows = []
    for shape_set in ("paper", "all"):
        for model in PAPER_TABLE2:
            s = summarise(runs, shape_set, model)
            if s is None:
                continue
            held = f"{s['heldout'].mean():.2f}" if s["heldout"].size else "-"
            noise = " / ".join(f"{v:.2f}" for v in s["noise"].values())
            rows.append([shape_set, MODEL_NAMES[model], " ".join(f"{v:.2f}" for v in s["per_seed"]), held,
                         f"{s['jerk']:.3g}", f"{s['dtw']:.3g}", noise, f"{s['train_s']:.0f}"])
    scales = " / ".join(next(iter(runs))["noise_sweep"].keys()) if runs else "-"
    return (f"## Every run\n\nNoise sweep: mean Fréchet with Gaussian noise of std {scales} (dataset units) on the "
            "fed-back position.\n\n" + markdown_table(["shapes", "model", "Fréchet per seed", "held-out", "jerk",
                                                        "velocity DTW", "noise sweep", "train s"], rows))


def render_report(runs: list[dict], figures: pathlib.Path, doc_dir: pathlib.Path) -> str:
    """The Markdown of docs/results/multitask.md; overlay links relative to ``doc_dir``."""
    parts = [_HEAD]
    esl, ff = summarise(runs, "paper", "esl"), summarise(runs, "paper", "ff")
    if esl is not None and ff is not None:
        ok = esl["frechet"] < PAPER_TABLE2["esl"][0] and esl["frechet"] < ff["frechet"]
        parts.append(f"**Outcome.** Multi-task ESL {esl['frechet']:.2f} (paper 4.19) vs our FF {ff['frechet']:.2f}: "
                     + ("the bar (below the paper and below FF) is met." if ok else
                        "the bar (below the paper's 4.19 and below our FF) is **not met**; see the notes."))
    devices = sorted({r["device"] for r in runs})
    parts.append(f"## Table 2: the paper's 10 letters (C G J L N P R S W Z)\n\nDevice of our runs: "
                 f"{', '.join(devices)}. Mean ± std over seeds (count in brackets).\n\n"
                 + format_table2(runs, "paper"))
    parts.append("## All 30 LASA shapes (first seed)\n\n" + format_table2(runs, "all"))
    parts.append(_every_run(runs))
    per = {m: s for m in PAPER_TABLE2 if (s := summarise(runs, "all", m)) is not None}
    if per:
        shapes = list(next(iter(per.values()))["per_shape"])
        prow = [[s] + [f"{per[m]['per_shape'][s]:.2f}" for m in per] for s in shapes]
        parts.append("## Per shape (all-30 models, mean Fréchet over the 7 demos)\n\n"
                     + markdown_table(["shape"] + [MODEL_NAMES[m] for m in per], prow))
    figs = sorted(figures.glob("overlay_*.png"))
    if figs:
        parts.append("## Overlays\n\n" + "\n".join(f"![{f.stem}]({os.path.relpath(f, doc_dir)})" for f in figs))
    parts.append(_NOTES)
    return "\n\n".join(parts) + "\n"


def write_report(runs_dir: str | os.PathLike, out: str | os.PathLike, figures: str | os.PathLike) -> str:
    """Writes the Markdown report and the overlay grids; returns the Markdown."""
    runs, figures = load_runs(runs_dir), pathlib.Path(figures)
    for r in runs:
        overlay_grid(figures / f"overlay_{r['dir'].name}.png", r["dir"],
                     f"{MODEL_NAMES[r['model']]} — {r['set']} shapes, seed {r['seed']}")
    text = render_report(runs, figures, pathlib.Path(out).parent)
    atomic_write.write_text(out, text)
    return text
