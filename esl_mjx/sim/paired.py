"""Paired comparison of two models scored on the same arms: mean difference and a bootstrap CI.

``eval.sim`` gives arm ``i`` of every run the same noise keys and start, so two labels that pool
the same number of runs pair arm for arm: the per-arm difference ``other - base`` removes the
noise draws' own spread (a drawing that leaves the board under one model often does under the
other). Several files (evaluations with other ``--seed`` keys) are concatenated. The CI is the
percentile bootstrap of the mean difference over arms; arms of one run share its policy, so it
speaks for these trained policies, and the per-seed means beside it for the seeds.
"""

from __future__ import annotations

import os

import numpy as np

from esl_mjx.errors import InvalidConfigError, RunFileError
from esl_mjx.run.run_dir import read_json

__all__ = ["paired_difference", "read_results", "entry_levels", "load_pairs", "levels", "format_row", "HEADER"]

HEADER = (f"{'sigma':>7} {'arms':>5} {'base':>8} {'other':>8} {'diff':>8}  95% CI            other better  "
          "seed means (base -> other)")


def paired_difference(base, other, resamples: int = 20000, seed: int = 0, level: float = 0.95) -> dict:
    """Mean of ``other - base`` over paired arms, its percentile-bootstrap CI, and counts.

    >>> r = paired_difference([3.0, 5.0, 4.0, 6.0], [2.0, 4.0, 3.0, 5.0])
    >>> r["diff"], r["ci"], r["other_better"], r["n"]
    (-1.0, (-1.0, -1.0), 4, 4)
    """
    a, b = np.asarray(base, np.float64), np.asarray(other, np.float64)
    if a.shape != b.shape or a.ndim != 1 or not len(a):
        raise InvalidConfigError(f"paired scores need two equal non-empty 1-D arrays, got {a.shape} and {b.shape}")
    if not 0 < level < 1:
        raise InvalidConfigError(f"level must be in (0, 1), got {level!r}")
    d = b - a
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    for start in range(0, resamples, 1000):  # bounded memory: 1000 resamples of n arms at a time
        k = min(1000, resamples - start)
        means[start:start + k] = d[rng.integers(0, len(d), size=(k, len(d)))].mean(axis=1)
    lo, hi = np.percentile(means, [50 * (1 - level), 50 * (1 + level)])
    return dict(n=int(len(d)), base_mean=float(a.mean()), other_mean=float(b.mean()), diff=float(d.mean()),
                ci=(float(lo), float(hi)), level=level, p_not_lower=float(np.mean(means >= 0)),
                other_better=int((d < 0).sum()), median_diff=float(np.median(d)))


def read_results(path: str | os.PathLike) -> dict:
    """The ``results`` (model label -> entry) of a ``sim_eval.json``; a typed error naming it if unreadable."""
    try:
        return read_json(path)["results"]
    except (RunFileError, KeyError, TypeError) as e:
        raise InvalidConfigError(f"cannot read sim_eval results from {str(path)!r}: {e}") from None


def entry_levels(entry: dict) -> list[str]:
    """The noise levels (``"0.005"``, ...) of one model's entry of :func:`read_results`."""
    return [k for k, v in entry.items() if isinstance(v, dict)]


def levels(path: str | os.PathLike, label: str) -> list[str]:
    """The noise levels of model ``label`` in a ``sim_eval.json``."""
    res = read_results(path)
    if label not in res:
        raise InvalidConfigError(f"{str(path)!r} has no model {label!r}; it has {sorted(res)}")
    return entry_levels(res[label])


def load_pairs(paths, base: str, other: str, sigma: str) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Per-arm Fréchet of ``base`` and ``other`` at ``sigma`` over ``sim_eval.json`` files, and the
    per-file seed means ``[(base, other), ...]`` of each file's runs."""
    a, b, seeds_a, seeds_b = [], [], [], []
    for path in paths:
        res = read_results(path)
        for label in (base, other):
            if label not in res:
                raise InvalidConfigError(f"{str(path)!r} has no model {label!r}; it has {sorted(res)}")
        if sigma not in res[base] or sigma not in res[other]:
            raise InvalidConfigError(f"{str(path)!r} has no noise level {sigma!r}")
        la, lb = res[base][sigma], res[other][sigma]
        if "frechet" not in la or "frechet" not in lb:
            raise InvalidConfigError(f"{str(path)!r} keeps no per-arm scores (written by an older eval.sim): "
                                     "re-run eval.sim")
        if len(la["frechet"]) != len(lb["frechet"]) or la["diverged_arms"] or lb["diverged_arms"]:
            raise InvalidConfigError(f"{str(path)!r}: {base!r} and {other!r} at sigma {sigma} do not pair arm for arm "
                                     f"({len(la['frechet'])} vs {len(lb['frechet'])} scored, diverged arms dropped)")
        a.append(la["frechet"]), b.append(lb["frechet"])
        seeds_a.append(la["frechet_seed_means"]), seeds_b.append(lb["frechet_seed_means"])
    return np.concatenate(a), np.concatenate(b), seeds_a, seeds_b


def format_row(sigma: str, r: dict, seeds_a: list, seeds_b: list) -> str:
    """One line of the comparison table under :data:`HEADER`."""
    per_seed = "; ".join(" ".join(f"{x:.2f}->{y:.2f}" for x, y in zip(xa, xb)) for xa, xb in zip(seeds_a, seeds_b))
    return (f"{sigma:>7} {r['n']:5d} {r['base_mean']:8.2f} {r['other_mean']:8.2f} {r['diff']:8.2f}  "
            f"[{r['ci'][0]:7.2f}, {r['ci'][1]:7.2f}]  {r['other_better']:4d}/{r['n']:<4d}    {per_seed}")
