"""The prose and tables of docs/results_multitask.md, rendered from the runs' metrics."""

from __future__ import annotations

import os
import pathlib

from eval.table_multi import MODEL_NAMES, PAPER_TABLE2, _markdown, format_table2, summarise

__all__ = ["render_report"]

_HEAD = """# Multi-task results (paper, Table 2): one model draws every character

Produced by one command (training, then this report):

    python -m train.lasa_multi_sweep --runs runs/multi && \\
        python -m eval.table_multi --runs runs/multi --out docs/results_multitask.md

**Setting.** The paper's Fig. 1 architecture (`esl_mjx/multitask/model.py`): pen position → MLP token;
64 × 64 Gaussian-splatted image of the character (`esl_mjx/data/character_image.py`) → ResNet token
(3 pre-activation residual stages 16/32/64, GroupNorm, global mean pool); the two tokens (+ a
learnt token-type embedding) → 2 pre-LN self-attention blocks (4 heads, d = 64) → concatenated →
Linear → added to `W_in u` → Echo State Layer (App. C multi-task table: 5000 nodes, p 0.01,
inputs ±0.1, dynamics ±0.5, S 0.2, α 0.25) → readout MLP (5000 → 48 → 96) → 48-point chunk.
FF and FF + Ensemble use the same conditioner and readout without the reservoir (ensembling:
ACT weights exp(−0.01 i), a query every 24 points). The **ESN** has no learnable input map, so
the task enters as a one-hot of the shape appended to the pen position (`W_in` is 5000 × (2 + S),
same ±0.1 range) and the readout is ridge regression (λ 1e-6) on teacher-forced states.
Training: Alg. 1 with teacher forcing, all 7 demos of every shape per step (full batch), AdamW
wd 1e-4, clip 1.0, warmup-cosine 1e-7 → 1e-3 → 1e-5 over 10 + 2000 steps (App. C). Metrics:
every demo of every shape drawn closed-loop from its start point (21 chunks, 1009 points),
discrete Fréchet against that demo, in dataset units. **Held-out demo:** a second model is
trained on demos 1–6 of every shape and draws demo 7 from its start point (first seed only).
"""

_NOTES = """## Deviations and notes

- BPTT through the reservoir keeps the leak path and the tanh but stops the gradient through
  `W x(t−1)` (its Jacobian is ≈ αS = 0.05 of the leak's 0.75): the forward pass is exact and
  `tests/test_multitask.py` bounds the gradient's deviation. It removes the backward gather.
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


def _rel(path: pathlib.Path, base: pathlib.Path) -> str:
    return os.path.relpath(path, base)


def render_report(runs: list[dict], figures: pathlib.Path, doc_dir: pathlib.Path) -> str:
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
    parts.append("## Every run\n\nNoise sweep: mean Fréchet with Gaussian noise of std "
                 f"{' / '.join(next(iter(runs))['noise_sweep'].keys()) if runs else '-'} (dataset units) on the "
                 "fed-back position.\n\n" + _markdown(
                     ["shapes", "model", "Fréchet per seed", "held-out", "jerk", "velocity DTW", "noise sweep",
                      "train s"], rows))
    per = {m: summarise(runs, "all", m) for m in PAPER_TABLE2}
    per = {m: s for m, s in per.items() if s is not None}
    if per:
        shapes = list(next(iter(per.values()))["per_shape"])
        prow = [[s] + [f"{per[m]['per_shape'][s]:.2f}" for m in per] for s in shapes]
        parts.append("## Per shape (all-30 models, mean Fréchet over the 7 demos)\n\n"
                     + _markdown(["shape"] + [MODEL_NAMES[m] for m in per], prow))
    figs = sorted(figures.glob("overlay_*.png"))
    if figs:
        parts.append("## Overlays\n\n" + "\n".join(f"![{f.stem}]({_rel(f, doc_dir)})" for f in figs))
    parts.append(_NOTES)
    return "\n\n".join(parts) + "\n"

