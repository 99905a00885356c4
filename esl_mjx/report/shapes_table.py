"""The held-out table over many shapes: one row per shape, every model's fold mean and worst fold,
and the issue-18 bar counted over the shapes.

Reads the table of :func:`esl_mjx.report.protocols.protocol_table`. For each shape and variant:
the held-out Fréchet (mean over seeds of each seed's mean over its folds) and the worst single
fold. The bar, for a model ``esl`` against ``ff`` and ``ff_ens``:

* wins: shapes where ``esl``'s held-out mean ≤ min(``ff``'s, ``ff_ens``'s);
* worst-fold ratio: ``esl``'s worst fold / ``ff``'s worst fold, and the shapes where it is ≤ 2;
* with ``priors`` (the no-model start predictors of :mod:`esl_mjx.report.heldout_floor`): the shapes
  where ``esl`` ≤ the best of them, a bar no parameter-free guess from the start meets; with
  ``baselines``: for each, the shapes where ``esl`` ≤ it.

>>> t = {("e", "A"): {"heldout": {"mean": 1.0}, "heldout_worst": (2.0, 0, 0), "folds_per_seed": 7},
...      ("f", "A"): {"heldout": {"mean": 3.0}, "heldout_worst": (1.5, 1, 0), "folds_per_seed": 7},
...      ("g", "A"): {"heldout": {"mean": 2.0}, "heldout_worst": (4.0, 2, 0), "folds_per_seed": 7}}
>>> s = shape_bar(t, "e", "f", "g")
>>> s["wins"], s["worst_ratio"]["A"]
(['A'], 1.3333333333333333)
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["shape_bar", "format_shapes_table"]


def shape_bar(table: dict[tuple[str, str], dict[str, Any]], esl: str, ff: str, ff_ens: str) -> dict[str, Any]:
    """Over the shapes where all three models have held-out runs: ``shapes``, ``wins`` (``esl`` ≤
    min(``ff``, ``ff_ens``)), ``worst_ratio`` ({shape: esl worst / ff worst}), ``ratio_ok`` (≤ 2)."""
    shapes = sorted(s for (v, s) in table if v == esl and all("heldout" in table.get((m, s), {}) for m in (esl, ff, ff_ens)))
    mean = {(v, s): table[(v, s)]["heldout"]["mean"] for v in (esl, ff, ff_ens) for s in shapes}
    wins = [s for s in shapes if mean[(esl, s)] <= min(mean[(ff, s)], mean[(ff_ens, s)])]
    ratio = {s: table[(esl, s)]["heldout_worst"][0] / table[(ff, s)]["heldout_worst"][0] for s in shapes}
    return {"shapes": shapes, "wins": wins, "worst_ratio": ratio, "ratio_ok": [s for s in shapes if ratio[s] <= 2.0]}


def format_shapes_table(table: dict[tuple[str, str], dict[str, Any]], variants: list[str], esl: str = "esl_cv",
                        ff: str = "ff", ff_ens: str = "ff_ens", protocol: str = "heldout",
                        priors: tuple[str, ...] = (), baselines: tuple[str, ...] = ()) -> str:
    """Markdown: a row per shape (``variant`` cells: held-out mean / worst fold, ``*`` where
    fewer than 7 folds ran), then the medians and the bar of :func:`shape_bar` (and ``esl`` against
    the best of ``priors`` on each shape where they all ran); ``protocol="train"``: the paper's
    protocol instead (cells: mean over seeds), without the bar."""
    if protocol == "train":
        return _train_table(table, variants)
    shapes = sorted({s for (v, s) in table if v in variants and "heldout" in table[(v, s)]}, key=str.lower)
    lines = ["| shape | " + " | ".join(f"{v} held-out / worst fold" for v in variants) + " |",
             "|---" * (1 + len(variants)) + "|"]
    for s in shapes:
        cells = []
        for v in variants:
            row = table.get((v, s), {})
            if "heldout" not in row:
                cells.append("-")
                continue
            part = "*" if row["folds_per_seed"] < 7 else ""
            cells.append(f"{row['heldout']['mean']:.2f} / {row['heldout_worst'][0]:.2f}{part}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    med = []
    for v in variants:
        vals = [table[(v, s)]["heldout"]["mean"] for s in shapes if "heldout" in table.get((v, s), {})]
        med.append(f"{np.median(vals):.2f} / mean {np.mean(vals):.2f} ({len(vals)} shapes)" if vals else "-")
    lines.append("| **median** | " + " | ".join(med) + " |")
    bar = shape_bar(table, esl, ff, ff_ens)
    n = len(bar["shapes"])
    worst = max(bar["worst_ratio"].items(), key=lambda kv: kv[1]) if n else ("-", float("nan"))
    lines += ["", _count_line(esl, f"min({ff}, {ff_ens})", bar["shapes"], bar["wins"]),
              f"{esl}'s worst fold ≤ 2× {ff}'s on {len(bar['ratio_ok'])} of {n} shapes; "
              f"largest ratio {worst[1]:.2f} ({worst[0]})."]
    mean = {k: row["heldout"]["mean"] for k, row in table.items() if "heldout" in row}
    refs = [(f"the best of {', '.join(priors)}", {s: min(mean[(v, s)] for v in priors) for s in bar["shapes"]
                                                 if priors and all((v, s) in mean for v in priors)})]
    refs += [(b, {s: mean[(b, s)] for s in bar["shapes"] if (b, s) in mean}) for b in baselines]
    for label, ref in refs:
        if ref:
            lines.append(_count_line(esl, label, list(ref), [s for s in ref if mean[(esl, s)] <= ref[s]]))
    return "\n".join(lines)


def _count_line(esl: str, label: str, shapes: list[str], below: list[str]) -> str:
    """One count of the bar: ``esl`` ≤ ``label`` on ``below`` of ``shapes``, and the shapes where not."""
    return (f"{esl} ≤ {label} held out on {len(below)} of {len(shapes)} shapes; "
            f"not on: {', '.join(s for s in shapes if s not in below) or 'none'}.")


def _train_table(table: dict[tuple[str, str], dict[str, Any]], variants: list[str]) -> str:
    """Cells: mean ± std over seeds (the mean alone for one seed); then the median and mean over
    shapes, and on how many shapes (of those every variant ran) each variant is the lowest."""
    shapes = sorted({s for (v, s) in table if v in variants and "train" in table[(v, s)]}, key=str.lower)
    lines = ["| shape | " + " | ".join(f"{v} train protocol" for v in variants) + " |", "|---" * (1 + len(variants)) + "|"]

    def cell(v, s):
        st = table.get((v, s), {}).get("train")
        if st is None:
            return "-"
        return f"{st['mean']:.2f}" + (f" ± {st['std']:.2f}" if st["std"] is not None else "")

    for s in shapes:
        lines.append(f"| {s} | " + " | ".join(cell(v, s) for v in variants) + " |")
    seeds = {table[k]["train"]["n"] for k in table if k[0] in variants and "train" in table[k]}
    means = {v: [table[(v, s)]["train"]["mean"] for s in shapes if "train" in table.get((v, s), {})] for v in variants}
    full = [s for s in shapes if all("train" in table.get((v, s), {}) for v in variants)]
    best = [min(variants, key=lambda v: table[(v, s)]["train"]["mean"]) for s in full]
    lines.append("| **median** | " + " | ".join(f"{np.median(means[v]):.2f}" for v in variants) + " |")
    lines.append("| **mean over shapes** | " + " | ".join(f"{np.mean(means[v]):.2f}" for v in variants) + " |")
    lines.append(f"| **lowest on (of {len(full)} shapes)** | " + " | ".join(str(best.count(v)) for v in variants) + " |")
    return "\n".join(lines) + f"\n\n({len(shapes)} shapes; seeds per cell: {', '.join(map(str, sorted(seeds)))})"
