"""Paired comparison of two models scored on the same arms: mean difference and a bootstrap CI.

    python -m eval.paired SIM_EVAL_JSON... --base "ESL (kinematic)" --other "ESL (end to end, embed, lr 1e-05)"
        [--sigma 0.005,0.01] [--resamples 20000] [--seed 0]

``eval.sim`` gives arm ``i`` of every run the same noise keys and start, so two labels that pool
the same number of runs pair arm for arm: the per-arm difference ``other - base`` removes the
noise draws' own spread (a drawing that leaves the board under one model often does under the
other). Several files (evaluations with other ``--seed`` keys) are concatenated. The CI is the
percentile bootstrap of the mean difference over arms; arms of one run share its policy, so it
speaks for these trained policies, and the per-seed means beside it for the seeds.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli

__all__ = ["paired_difference", "load_pairs", "main"]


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


def load_pairs(paths, base: str, other: str, sigma: str) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Per-arm Fréchet of ``base`` and ``other`` at ``sigma`` over ``sim_eval.json`` files, and the
    per-file seed means ``[(base, other), ...]`` of each file's runs."""
    a, b, seeds_a, seeds_b = [], [], [], []
    for path in paths:
        try:
            res = json.loads(pathlib.Path(path).read_text())["results"]
        except (OSError, ValueError, KeyError) as e:
            raise InvalidConfigError(f"cannot read sim_eval results from {str(path)!r}: {e}") from None
        for label in (base, other):
            if label not in res:
                raise InvalidConfigError(f"{str(path)!r} has no model {label!r}; it has {sorted(res)}")
        if sigma not in res[base] or sigma not in res[other]:
            raise InvalidConfigError(f"{str(path)!r} has no noise level {sigma!r}")
        la, lb = res[base][sigma], res[other][sigma]
        if "frechet" not in la or "frechet" not in lb:
            raise InvalidConfigError(f"{str(path)!r} keeps no per-arm scores (written before session 4): re-run eval.sim")
        if len(la["frechet"]) != len(lb["frechet"]) or la["diverged_arms"] or lb["diverged_arms"]:
            raise InvalidConfigError(f"{str(path)!r}: {base!r} and {other!r} at sigma {sigma} do not pair arm for arm "
                                     f"({len(la['frechet'])} vs {len(lb['frechet'])} scored, diverged arms dropped)")
        a.append(la["frechet"]), b.append(lb["frechet"])
        seeds_a.append(la["frechet_seed_means"]), seeds_b.append(lb["frechet_seed_means"])
    return np.concatenate(a), np.concatenate(b), seeds_a, seeds_b


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.paired", description=__doc__.split("\n")[0])
    p.add_argument("files", nargs="+", metavar="SIM_EVAL_JSON")
    p.add_argument("--base", required=True)
    p.add_argument("--other", required=True)
    p.add_argument("--sigma", default=None, help="noise levels (default: every level of the first file)")
    p.add_argument("--resamples", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.resamples < 100:
        raise InvalidConfigError(f"--resamples must be >= 100, got {args.resamples}")
    if args.sigma is None:
        try:
            first = json.loads(pathlib.Path(args.files[0]).read_text())["results"][args.base]
        except (OSError, ValueError, KeyError) as e:
            raise InvalidConfigError(f"cannot read model {args.base!r} from {args.files[0]!r}: {e}") from None
        sigmas = [k for k, v in first.items() if isinstance(v, dict)]
    else:
        sigmas = [f"{s:g}" for s in parse_floats(args.sigma, "--sigma")]
    print(f"{'sigma':>7} {'arms':>5} {'base':>8} {'other':>8} {'diff':>8}  95% CI            other better  seed means (base -> other)")
    for sigma in sigmas:
        a, b, sa, sb = load_pairs(args.files, args.base, args.other, sigma)
        r = paired_difference(a, b, args.resamples, args.seed)
        per_seed = "; ".join(" ".join(f"{x:.2f}->{y:.2f}" for x, y in zip(xa, xb)) for xa, xb in zip(sa, sb))
        print(f"{sigma:>7} {r['n']:5d} {r['base_mean']:8.2f} {r['other_mean']:8.2f} {r['diff']:8.2f}  "
              f"[{r['ci'][0]:7.2f}, {r['ci'][1]:7.2f}]  {r['other_better']:4d}/{r['n']:<4d}    {per_seed}")


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
