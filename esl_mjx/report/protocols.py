"""Table 1 on both protocols, from sweep summaries (``python -m train.sweep``'s ``summary.json``).

A summary maps ``<variant>/<shape>/<tag>_seed<s>`` to one run's numbers (``tag``: ``train`` for
the paper's protocol, ``fold<k>`` for one held-out fold). Per variant and shape:

* held-out: each seed's mean over its 7 folds, then the mean ± std over seeds and a 95%
  Student-t interval over the seed means (n seeds, t_{0.975, n-1}); the worst single fold;
* train protocol: the mean ± std over seeds and the same interval.

>>> seed_stats([2.0, 2.0, 2.0])["mean"], seed_stats([2.0])["ci95"]
(2.0, None)
"""

from __future__ import annotations

import collections
import math
import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from esl_mjx.errors import RunFileError
from esl_mjx.report.table1 import PAPER
from esl_mjx.run.run_dir import read_json

__all__ = ["METRICS", "load_summaries", "seed_stats", "protocol_table", "format_protocol_table", "format_warm_start_table",
           "format_warm_start_runs", "paired_against", "format_paired"]


def load_summaries(paths: Iterable[str | os.PathLike], replace: Iterable[str | os.PathLike] = (),
                   variants: Iterable[str] | None = None) -> dict[str, dict[str, Any]]:
    """Every run of the given summary files, by name (``variants``: only those variants' runs).

    A run named in two of ``paths`` must hold the same values in both: otherwise which one a table shows
    would depend on the order of the files, so :class:`RunFileError` names the run and both files. A
    file of ``replace`` (read after ``paths``, in order) may replace a run read before it: a re-run that
    the caller chose to prefer, said on the command line rather than implied by the order.
    """
    runs: dict[str, dict[str, Any]] = {}
    source: dict[str, str] = {}
    wanted = None if variants is None else set(variants)
    for p, replaces in [(p, False) for p in paths] + [(p, True) for p in replace]:
        for name, run in read_json(p).items():
            if wanted is not None and name.split("/", 1)[0] not in wanted:
                continue
            if name.count("/") != 2 or "_seed" not in name or not isinstance(run, dict) or "frechet_mean" not in run:
                raise RunFileError(f"{p}: {name!r} is not a sweep run (variant/shape/tag_seedN with a frechet_mean)")
            if name in runs and runs[name] != run and not replaces:
                raise RunFileError(f"run {name!r} differs between {source[name]} and {p}: pass one of them, "
                                   f"or the one to keep with --replace")
            runs[name], source[name] = run, str(p)
    return runs


def seed_stats(values: list[float]) -> dict[str, Any]:
    """Mean, std (ddof 1) and 95% Student-t interval of per-seed values (no interval for one seed)."""
    from scipy import stats

    v = np.asarray(values, np.float64)
    n = len(v)
    if n < 2:
        return {"mean": float(v.mean()), "std": None, "ci95": None, "n": n}
    sd = float(v.std(ddof=1))
    h = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return {"mean": float(v.mean()), "std": sd, "ci95": (float(v.mean() - h), float(v.mean() + h)), "n": n}


def _push(r: dict[str, Any], key: str, which: int = 0) -> float:
    """``key`` of the r = 5 push after push query ``which`` of a run's ``push`` (0: about a quarter of the
    drawing, 1: about half)."""
    if not r.get("push"):
        raise RunFileError(f"run {r.get('shape')!r} seed {r.get('seed')!r} has no push metrics (trained before them)")
    return r["push"]["by"][f"r5_q{r['push']['after'][which]}"][key]


METRICS = {"frechet": lambda r: r["frechet_mean"],
           "final_distance": lambda r: r["convergence"]["final_distance_mean"],
           "start_r2": lambda r: r["start_perturbation"]["2.0"], "start_r5": lambda r: r["start_perturbation"]["5.0"],
           "latency_ms": lambda r: r["latency_ms"],
           "push_tail": lambda r: _push(r, "rho_tail_median"), "push_end": lambda r: _push(r, "rho_end_median"),
           "push_frechet": lambda r: _push(r, "pushed_frechet_median"),
           "push_tail_half": lambda r: _push(r, "rho_tail_median", 1), "push_end_half": lambda r: _push(r, "rho_end_median", 1),
           "push_frechet_half": lambda r: _push(r, "pushed_frechet_median", 1)}
# Which entry of the paper's (Fréchet, latency ms) pair of :data:`~esl_mjx.report.table1.PAPER` a metric is.
_PAPER_INDEX = {"frechet": 0, "latency_ms": 1}


def protocol_table(runs: dict[str, dict[str, Any]], metric: str = "frechet") -> dict[tuple[str, str], dict[str, Any]]:
    """``{(variant, shape): {"heldout": stats, "heldout_worst": (value, fold, seed), "train": stats,
    "folds_per_seed": n}}`` of one of :data:`METRICS` (Fréchet by default; ``final_distance``: the
    convergence probe's distance of the last point to the demo's end after twice its length;
    ``start_r2`` / ``start_r5``: Fréchet from starts displaced by 2 / 5 units; ``latency_ms``: the
    run's drawing latency; ``push_tail`` / ``push_end`` / ``push_frechet``: the median ρ_tail, ρ_end and
    pushed Fréchet of a push of 5 units after the query at about a quarter of the drawing, and with
    ``_half`` after the query at about half of it, :mod:`esl_mjx.learn.push`) from :func:`load_summaries`."""
    if metric not in METRICS:
        from esl_mjx.errors import InvalidConfigError

        raise InvalidConfigError(f"metric {metric!r}: valid: {', '.join(METRICS)}")
    value = METRICS[metric]
    held = collections.defaultdict(lambda: collections.defaultdict(dict))  # (v, s) -> seed -> fold -> value
    train = collections.defaultdict(dict)
    for name, r in runs.items():
        variant, shape, tag = name.split("/")
        seed = int(tag.rsplit("_seed", 1)[1])
        if tag.startswith("train"):
            train[(variant, shape)][seed] = value(r)
        elif tag.startswith("fold"):
            held[(variant, shape)][seed][int(tag[4:].split("_")[0])] = value(r)
    out = {}
    for key in sorted(set(held) | set(train)):
        row: dict[str, Any] = {}
        if key in held:
            seeds = held[key]
            row["folds_per_seed"] = min(len(f) for f in seeds.values())
            row["heldout"] = seed_stats([float(np.mean(list(f.values()))) for f in seeds.values()])
            row["heldout_worst"] = max((v, k, s) for s, f in seeds.items() for k, v in f.items())
        if key in train:
            row["train"] = seed_stats(list(train[key].values()))
        out[key] = row
    return out


def paired_against(table: dict[tuple[str, str], dict[str, Any]], variants, reference: str, shapes,
                   resamples: int = 10000) -> dict[str, dict[str, Any]]:
    """Per variant, the held-out value of the table's metric paired with ``reference``'s shape by shape:
    the difference ``variant − reference`` of their held-out means (each the mean over seeds of the
    fold mean) on the shapes of ``shapes`` that both have, its mean and percentile-bootstrap 95% CI
    over shapes (:func:`esl_mjx.sim.paired.paired_difference`), and the shapes where the variant is below.

    >>> t = {(v, s): {"heldout": {"mean": m}} for v, s, m in (("a", "X", 1.0), ("a", "Y", 3.0), ("r", "X", 2.0),
    ...                                                         ("r", "Y", 4.0))}
    >>> r = paired_against(t, ["a"], "r", ["X", "Y"])["a"]
    >>> r["diff"], r["ci"], r["other_better"], r["n"]
    (-1.0, (-1.0, -1.0), 2, 2)
    """
    from esl_mjx.sim.paired import paired_difference

    out = {}
    for v in variants:
        both = [s for s in shapes if "heldout" in table.get((v, s), {}) and "heldout" in table.get((reference, s), {})]
        if both:
            out[v] = paired_difference([table[reference, s]["heldout"]["mean"] for s in both],
                                       [table[v, s]["heldout"]["mean"] for s in both], resamples)
    return out


def format_paired(paired: dict[str, dict[str, Any]], reference: str, metric: str = "frechet") -> str:
    """Markdown of :func:`paired_against`: one row per variant."""
    lines = [f"| variant | shapes | {metric} held out | {reference} | difference (mean over shapes) | 95% CI "
             f"| shapes below {reference} |", "|---|---|---|---|---|---|---|"]
    for v, r in paired.items():
        lo, hi = r["ci"]
        lines.append(f"| {v} | {r['n']} | {r['other_mean']:.2f} | {r['base_mean']:.2f} | {r['diff']:+.2f} "
                     f"| [{lo:+.2f}, {hi:+.2f}] | {r['other_better']} |")
    return "\n".join(lines)


def _cell(st: dict[str, Any] | None) -> str:
    if st is None:
        return "-"
    if st["std"] is None:
        return f"{st['mean']:.2f} (1 seed)"
    lo, hi = st["ci95"]
    return f"{st['mean']:.2f} ± {st['std']:.2f} [{lo:.2f}, {hi:.2f}]"


def format_protocol_table(table: dict[tuple[str, str], dict[str, Any]], shapes=("Sshape", "CShape", "LShape"),
                          metric: str = "frechet") -> str:
    """Markdown: one row per variant, per shape the held-out and train-protocol values of ``metric``
    (the one :func:`protocol_table` was given), the paper's Table 1 value beside the train protocol
    where the variant is one of its models and the paper reports the metric (Fréchet, latency)."""
    index = _PAPER_INDEX.get(metric)
    variants = sorted({v for v, _ in table}, key=lambda v: (v not in PAPER, v))
    head = "| variant | " + " | ".join(f"{s} held-out (fold mean) | {s} worst fold | {s} train protocol" for s in shapes)
    lines = [head + " |", "|---" * (1 + 3 * len(shapes)) + "|"]
    for v in variants:
        cells = []
        for s in shapes:
            row = table.get((v, s), {})
            worst = row.get("heldout_worst")
            paper = PAPER.get(v, {}).get(s)
            shown = paper and index is not None and "train" in row
            tr = _cell(row.get("train")) + (f" (paper {paper[index]})" if shown else "")
            folds = row.get("folds_per_seed")
            held = _cell(row.get("heldout")) + (f" ({folds} folds)" if folds not in (None, 7) else "")
            cells += [held, "-" if worst is None else f"{worst[0]:.2f} (fold {worst[1]}, seed {worst[2]})", tr]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_warm_start_table(runs: dict[str, dict[str, Any]], shapes=("Sshape", "CShape", "LShape"),
                            training_demos: bool = False) -> str:
    """Markdown: for every variant with a warm start, the held-out Fréchet of the warm start and of
    the final (BPTT-trained) model, mean over the runs of each shape, and the relative change;
    ``training_demos``: the same on the demos the held-out runs trained on."""
    before, after = (("warm_start_frechet", "training_demos_frechet_mean") if training_demos
                     else ("warm_start_heldout_frechet", "frechet_mean"))
    acc = collections.defaultdict(lambda: ([], []))
    for name, r in runs.items():
        variant, shape, tag = name.split("/")
        if tag.startswith("fold") and r.get("warm_start_heldout_frechet") is not None and r.get(after) is not None:
            acc[(variant, shape)][0].append(r[before])
            acc[(variant, shape)][1].append(r[after])
    variants = sorted({v for v, _ in acc})
    lines = ["| variant | " + " | ".join(f"{s} warm start -> final (change)" for s in shapes) + " |",
             "|---" * (1 + len(shapes)) + "|"]
    for v in variants:
        cells = []
        for s in shapes:
            if (v, s) not in acc:
                cells.append("-")
                continue
            w, f = (float(np.mean(x)) for x in acc[(v, s)])
            cells.append(f"{w:.2f} -> {f:.2f} ({100 * (f - w) / w:+.0f}%, {len(acc[(v, s)][0])} runs)")
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_warm_start_runs(runs: dict[str, dict[str, Any]], shapes=("Sshape", "CShape", "LShape")) -> str:
    """Markdown, one row per held-out run with a warm start: its warm start -> final model on the
    held-out demo and on the demos it trained on, each with the relative change.

    >>> r = {"warm_start_heldout_frechet": 4.0, "frechet_mean": 3.0, "warm_start_frechet": 2.0,
    ...      "training_demos_frechet_mean": 2.5}
    >>> print(format_warm_start_runs({"v/Sshape/fold0_seed0": r}).splitlines()[-1])
    | v/Sshape/fold0_seed0 | 4.00 -> 3.00 (-25%) | 2.00 -> 2.50 (+25%) |
    """
    def cell(w, f):
        return f"{w:.2f} -> {f:.2f} ({100 * (f - w) / w:+.0f}%)"
    rows = []  # (variant, shape's place in shapes, tag): variants, then shapes in the given order
    for name, r in runs.items():
        variant, shape, tag = name.split("/")
        if shape in shapes and tag.startswith("fold") and r.get("warm_start_heldout_frechet") is not None:
            rows.append(((variant, shapes.index(shape), tag), f"| {name} | "
                         f"{cell(r['warm_start_heldout_frechet'], r['frechet_mean'])} | "
                         f"{cell(r['warm_start_frechet'], r['training_demos_frechet_mean'])} |"))
    header = ["| run | held out: warm start -> final | training demos: warm start -> final |", "|---|---|---|"]
    return "\n".join(header + [line for _, line in sorted(rows)])
