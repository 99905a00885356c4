"""The 30-shape table of pipeline runs (``train.sweep`` summaries) against the template rows and FF's
recorded folds, and the rule for the default ``esl`` that docs/recovery.md registers.

Every model is read on the folds the candidate ran (one per shape with ``--folds rotate``), so each
shape contributes one paired value per model: the templates' and FF's other folds are left out.
Per model, over the shapes:

- held-out Fréchet: the mean over shapes (of each shape's mean over its scored folds);
- ρ_tail after the push at a quarter / half of the drawing (r 5): the median over shapes of each
  fold's median over 8 directions (:mod:`esl_mjx.learn.push`);
- pushed Fréchet (r 5, each push time): the mean over shapes of each fold's median over directions;
- final distance to the goal when drawn to twice the demo's length: the mean over shapes.

The paired differences ``model − inner_prior`` take one value per shape and a percentile-bootstrap 95%
CI over shapes (:func:`esl_mjx.sim.paired.paired_difference`). The rule, with ``F`` the candidate:

1. pushed Fréchet of F − ``inner_prior``'s: CI below 0 at both push times;
2. held-out Fréchet of F − ``inner_prior``'s: the CI's lower end ≤ 0;
3. median ρ_tail of F ≤ 0.2 at both push times;
4. no fold of F above 2 × FF's worst recorded fold of that shape.

>>> v = {("a", "X"): {0: 1.0}, ("a", "Y"): {3: 2.0}, ("r", "X"): {0: 2.0, 1: 9.0}, ("r", "Y"): {3: 2.5, 4: 0.0}}
>>> on_folds(v, "r", folds_of(v, "a"))
{'X': 2.0, 'Y': 2.5}
"""

from __future__ import annotations

from typing import Any

import numpy as np

from esl_mjx.errors import InvalidConfigError, RunFileError
from esl_mjx.report.multitask_table import markdown_table
from esl_mjx.report.protocols import METRICS

__all__ = ["COLUMNS", "RHO_BAR", "fold_values", "folds_of", "on_folds", "paired", "rule", "table_text"]

# (header, metric of esl_mjx.report.protocols.METRICS, how shapes are pooled)
COLUMNS = (("held-out Fréchet", "frechet", np.mean), ("ρ_tail, push at ¼", "push_tail", np.median),
           ("ρ_tail, push at ½", "push_tail_half", np.median), ("pushed Fréchet, ¼", "push_frechet", np.mean),
           ("pushed Fréchet, ½", "push_frechet_half", np.mean), ("final distance", "final_distance", np.mean))
RHO_BAR = 0.2


def fold_values(runs: dict[str, dict[str, Any]], metric: str, seed: int = 0) -> dict[tuple[str, str], dict[int, float]]:
    """``{(variant, shape): {fold: value}}`` of the held-out runs of ``seed`` that hold ``metric``."""
    out: dict[tuple[str, str], dict[int, float]] = {}
    for name, r in runs.items():
        variant, shape, tag = name.split("/")
        if not tag.startswith("fold") or int(tag.rsplit("_seed", 1)[1]) != seed:
            continue
        try:
            value = METRICS[metric](r)
        except (RunFileError, KeyError, TypeError):
            continue  # a record without this metric (FF's predate the pushes): no cell
        out.setdefault((variant, shape), {})[int(tag[4:].split("_")[0])] = float(value)
    return out


def folds_of(values, candidate: str) -> dict[str, set[int]]:
    """``{shape: the folds candidate ran}``."""
    return {s: set(f) for (v, s), f in values.items() if v == candidate}


def on_folds(values, model: str, folds: dict[str, set[int]], shapes=None) -> dict[str, float]:
    """``{shape: model's mean over the folds of folds[shape] it has}`` (shapes where it has none left out)."""
    out = {}
    for s, wanted in sorted(folds.items()):
        have = values.get((model, s), {})
        common = sorted(wanted & set(have))
        if common and (shapes is None or s in shapes):
            out[s] = float(np.mean([have[k] for k in common]))
    return out


def paired(values, model: str, reference: str, folds, shapes=None) -> dict[str, Any] | None:
    """``model − reference`` per shape on ``folds`` (:func:`esl_mjx.sim.paired.paired_difference`); None if no shape."""
    from esl_mjx.sim.paired import paired_difference

    a, b = on_folds(values, reference, folds, shapes), on_folds(values, model, folds, shapes)
    both = sorted(set(a) & set(b))
    return paired_difference([a[s] for s in both], [b[s] for s in both]) if both else None


def _paired_or_refused(values, candidate, reference, folds, shapes) -> dict[str, Any]:
    d = paired(values, candidate, reference, folds, shapes)
    if d is None:
        raise InvalidConfigError(f"{reference!r} has none of the folds {candidate!r} ran")
    return d


def _ci(d) -> str:
    lo, hi = d["ci"]
    return f"{d['diff']:+.2f} [{lo:+.2f}, {hi:+.2f}] over {d['n']} shapes, below on {d['other_better']}"


def rule(by_metric, candidate: str, reference: str = "inner_prior", shapes=None) -> list[tuple[str, bool, str]]:
    """The registered rule for ``candidate`` on its own folds: ``[(condition, met, numbers)]``."""
    folds = folds_of(by_metric["frechet"], candidate)
    out = []
    for metric, when in (("push_frechet", "¼"), ("push_frechet_half", "½")):
        d = _paired_or_refused(by_metric[metric], candidate, reference, folds, shapes)
        out.append((f"pushed Fréchet, push at {when}, below {reference}'s (CI < 0)", d["ci"][1] < 0, _ci(d)))
    d = _paired_or_refused(by_metric["frechet"], candidate, reference, folds, shapes)
    out.append((f"held-out Fréchet not above {reference}'s (CI's lower end ≤ 0)", d["ci"][0] <= 0, _ci(d)))
    for metric, when in (("push_tail", "¼"), ("push_tail_half", "½")):
        rho = [x for (v, s), fs in by_metric[metric].items() if v == candidate and (shapes is None or s in shapes)
               for x in fs.values()]
        med = float(np.median(rho))
        out.append((f"median ρ_tail, push at {when}, ≤ {RHO_BAR:g}", med <= RHO_BAR, f"{med:.2f} over {len(rho)} folds"))
    fre = by_metric["frechet"]
    worst = {s: 2 * max(f.values()) for (v, s), f in fre.items() if v == "ff"}
    mine = [(s, k, x) for (v, s), fs in sorted(fre.items()) if v == candidate and s in worst
            and (shapes is None or s in shapes) for k, x in fs.items()]
    over = [(s, k, x) for s, k, x in mine if x > worst[s]]
    out.append(("no fold above 2 × FF's worst fold of its shape", not over,
                f"{len(over)} of {len(mine)} folds" + "".join(f"; {s} fold {k}: {x:.2f} > {worst[s]:.2f}" for s, k, x in over)))
    return out


def _bar_terms(by_metric, cand: str, folds, shapes) -> list[str]:
    """The question's bar beyond the rule: mean held-out Fréchet ≤ 0.9 × the shifted mean's and ≤ FF's (on
    the shapes both have), final distance ≤ 1 (mean over shapes)."""
    out = []
    mine = on_folds(by_metric["frechet"], cand, folds, shapes)
    for ref, factor in (("shifted_mean", 0.9), ("ff", 1.0)):
        theirs = on_folds(by_metric["frechet"], ref, folds, shapes)
        both = sorted(set(mine) & set(theirs))
        if both:
            a, b = np.mean([mine[s] for s in both]), factor * np.mean([theirs[s] for s in both])
            out.append(f"held-out Fréchet {a:.2f} ≤ {factor:g} × {ref} {b:.2f} over {len(both)} shapes: {'yes' if a <= b else 'no'}")
    final = list(on_folds(by_metric["final_distance"], cand, folds, shapes).values())
    if final:
        out.append(f"final distance {np.mean(final):.2f} ≤ 1: {'yes' if np.mean(final) <= 1 else 'no'}")
    return out


def table_text(runs: dict[str, dict[str, Any]], candidates, models, reference: str = "inner_prior",
               subsets: dict[str, Any] | None = None) -> str:
    """Per candidate and shape set (every shape, then each of ``subsets``, e.g. ``{"24 shapes": [...]}``):
    the table of ``models`` on the candidate's folds, each model minus ``reference`` paired by shape, and
    the rule."""
    by_metric = {m: fold_values(runs, m) for _, m, _ in COLUMNS}
    have = {v for v, _ in by_metric["frechet"]}
    for name in [*candidates, reference]:
        if name not in have:
            raise InvalidConfigError(f"{name!r} has no held-out runs in the files given (they hold {', '.join(sorted(have))})")
    parts = []
    for label, shapes in {"all shapes": None, **(subsets or {})}.items():
        for cand in candidates:
            folds = folds_of(by_metric["frechet"], cand)
            rows = []
            for model in models:
                cells = [on_folds(by_metric[m], model, folds, shapes) for _, m, _ in COLUMNS]
                if cells[0]:
                    rows.append([model, str(len(cells[0]))] + ["–" if not c else f"{pool(list(c.values())):.2f}"
                                                               for c, (_, _, pool) in zip(cells, COLUMNS)])
            parts.append(f"{label}, on the folds {cand} ran:\n\n"
                         + markdown_table(["model", "shapes"] + [h for h, _, _ in COLUMNS], rows))
            lines = []
            for model in (m for m in models if m != reference):
                cells = [f"{head} {_ci(d)}" for head, m, _ in (COLUMNS[0], COLUMNS[3], COLUMNS[4])
                         if (d := paired(by_metric[m], model, reference, folds, shapes)) is not None]
                if cells:
                    lines.append(f"- {model} − {reference}: " + "; ".join(cells))
            verdict = rule(by_metric, cand, reference, shapes)
            lines += [f"- the bar's other terms (not in the rule): {t}" for t in _bar_terms(by_metric, cand, folds, shapes)]
            parts.append("\n".join(lines))
            parts.append("\n".join(f"- {'met' if ok else 'NOT met'}: {cond}: {nums}" for cond, ok, nums in verdict)
                         + f"\n- the rule for {cand} ({label}): " + ("met" if all(ok for _, ok, _ in verdict) else "not met"))
    return "\n\n".join(parts)
