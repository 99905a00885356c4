"""A BPTT recipe variant of the multi-task ESL against the default, fold by fold, from gathered records.

Both sets of held-out runs (``eval.table_multi --gather`` files) are matched by (shapes, seed, fold).
Each row gives the fold's warm start on its held-out demos (the same model in both: the reservoir,
λ and warm start are chosen before the recipe), the default's recipe (peak, steps) and final score,
the variant's, the variant's validation score (mean over its validation demos: warm start → chosen
point) and what its *last* validation demo alone would have chosen at the variant's rates (the
one-demo rule). The summary's first line is the mean over the matched folds and on how many folds
each recipe is below the warm start; its second the per-fold relative change against the warm start,
``final / warm − 1``, as its mean over folds with a 95% Student-t interval (folds as the samples:
they share a seed, so the interval speaks for these folds' demos, not for seeds). Warm starts that differ by more than 1e-4 (relative) are refused:
the two runs would not share the model their recipes start from.

>>> rec = lambda fold, final, steps, curves: {"model": "esl", "set": "paper", "seed": 0, "protocol": "heldout",
...     "fold": fold, "frechet_mean": final, "warm_start_scored_frechet": 3.0, "bptt_steps": steps,
...     "lr_peak": 1e-3, "bptt": {"val_every": 100, "val_demo": 5, "warm_start_val_frechet": 2.0, "curves": curves,
...                               "curves_per_demo": {"5": curves}}}
>>> base = [rec(0, 3.3, 100, {"0.001": {"val_frechet": [2.0, 1.9]}})]
>>> var = [rec(0, 2.7, 0, {"0.001": {"val_frechet": [2.0, 2.1]}})]
>>> rows, summary = compare(base, var)
>>> rows[0]
['0', '0', '3.000', '1e-03, 100 → 3.300 (+10.0%)', '1e-03, 0 → 2.700 (-10.0%)', '2.000 → 2.000', '1e-03, 0']
>>> summary.splitlines()[0]
'mean over 1 folds: warm start 3.000, default 3.300 (below the warm start on 0), variant 2.700 (below on 1)'
>>> _, summary = compare(base + [rec(1, 2.4, 100, {})], var + [rec(1, 3.6, 0, {"0.001": {"val_frechet": [2.0]}})])
>>> summary.splitlines()[1]  # default +10%, -20%: mean -5%, half-width t(0.975, 1) * 21.21% / sqrt(2) = 190.6%
'change against the warm start over 2 folds (mean, 95% t interval): default -5.0% [-195.6%, +185.6%], variant +5.0% [-185.6%, +195.6%]'
"""

from __future__ import annotations

from esl_mjx.errors import InvalidConfigError
from esl_mjx.report.multitask_table import markdown_table
from esl_mjx.report.protocols import seed_stats

__all__ = ["HEADER", "compare", "comparison_text"]

HEADER = ("fold", "seed", "held out: warm start", "default: peak, steps → final", "variant: peak, steps → final",
          "variant's validation: warm start → chosen", "one validation demo would choose")


def _held_out(runs: list[dict], model: str) -> dict:
    return {(r["set"], r["seed"], r["fold"]): r for r in runs if r["model"] == model and r["protocol"] == "heldout"}


def _change(warm: float, final: float) -> str:
    return f"{final:.3f} ({100 * (final / warm - 1):+.1f}%)"


def _argmin(curves: dict, every: int) -> tuple[float, int, float]:
    """``(score, steps, rate)`` of the lowest point; fewer steps, then the lower rate, among equals."""
    s, k, lr = min((v, k, float(lr)) for lr, c in curves.items() for k, v in enumerate(c["val_frechet"]))
    return s, k * every, lr


def _relative(finals: list[float], warm: list[float]) -> str:
    st = seed_stats([100 * (f / w - 1) for f, w in zip(finals, warm)])
    ci = "" if st["ci95"] is None else f" [{st['ci95'][0]:+.1f}%, {st['ci95'][1]:+.1f}%]"
    return f"{st['mean']:+.1f}%{ci}"


def compare(base: list[dict], variant: list[dict], model: str = "esl") -> tuple[list[list[str]], str]:
    """``(rows under HEADER, summary line)`` of the folds both record sets hold."""
    b, v = _held_out(base, model), _held_out(variant, model)
    keys = sorted(set(b) & set(v), key=lambda k: (k[0], k[1], k[2]))
    if not keys:
        raise InvalidConfigError(f"no held-out {model} fold in both: default {sorted(b)}, variant {sorted(v)}")
    rows, warm, finals = [], [], {"default": [], "variant": []}
    for key in keys:
        rb, rv = b[key], v[key]
        w = rb["warm_start_scored_frechet"]
        if abs(rv["warm_start_scored_frechet"] - w) > 1e-4 * abs(w):
            raise InvalidConfigError(f"fold {key}: warm starts differ ({w} vs {rv['warm_start_scored_frechet']}): "
                                     "the recipes do not start from the same model")
        bp = rv["bptt"]
        chosen = _argmin(bp["curves"], bp["val_every"])
        one = _argmin(bp.get("curves_per_demo", {}).get(str(bp.get("val_demo")), bp["curves"]), bp["val_every"])
        rows.append([str(key[2]), str(key[1]), f"{w:.3f}",
                     f"{rb['lr_peak']:.0e}, {rb['bptt_steps']} → {_change(w, rb['frechet_mean'])}",
                     f"{rv['lr_peak']:.0e}, {rv['bptt_steps']} → {_change(w, rv['frechet_mean'])}",
                     f"{bp['warm_start_val_frechet']:.3f} → {chosen[0]:.3f}", f"{one[2]:.0e}, {one[1]}"])
        warm.append(w)
        finals["default"].append(rb["frechet_mean"])
        finals["variant"].append(rv["frechet_mean"])
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    below = {k: sum(f < w for f, w in zip(xs, warm)) for k, xs in finals.items()}
    summary = (f"mean over {len(keys)} folds: warm start {mean(warm):.3f}, default {mean(finals['default']):.3f} "
               f"(below the warm start on {below['default']}), variant {mean(finals['variant']):.3f} "
               f"(below on {below['variant']})\n"
               f"change against the warm start over {len(keys)} folds (mean, 95% t interval): "
               f"default {_relative(finals['default'], warm)}, variant {_relative(finals['variant'], warm)}")
    return rows, summary


def comparison_text(base: list[dict], variant: list[dict], model: str = "esl") -> str:
    """The Markdown table and its summary lines, each its own paragraph (a line right below a table would render as a row)."""
    rows, summary = compare(base, variant, model)
    return "\n\n".join([markdown_table(HEADER, rows).rstrip("\n"), *summary.splitlines()])
