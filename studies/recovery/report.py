"""The held-out table of the study, printed from its JSON records (``run`` per shape, ``runs`` of
pipeline-trained models): per shape and model, over the folds it ran,

- held-out Fréchet: mean over folds and the worst fold;
- ρ_tail / ρ_end at r 5 after queries 5 and 10: the median over folds × 8 directions;
- pushed Fréchet: the mean over folds × directions, both push times;
- first step after push: the median over folds × directions × both push times of how far the first
  point drawn after a push lands from the pushed pen (about one step, ~0.1–0.2 units: it steers back;
  about 5: it jumps back);
- final distance to the goal when drawn to twice the demo's length: mean over folds;
- for the recipes, the settings and λ their inner folds picked;

then the question's bar per shape for each candidate recipe present, and what the inner folds offered
(:func:`inner_trade_lines`). A pipeline protocol record (``docs/data/protocols/*.json``: run keys to
``metrics.json``) among the files gives *recorded* rows: the held-out Fréchet of its ``ff`` runs on
folds that no scored run covers (no pushes: those columns are "–"), so that the bar's "≤ FF" can be
read where FF was not rerun.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from esl_mjx.errors import RunFileError
from esl_mjx.report.multitask_table import markdown_table

__all__ = ["RECORDED", "CANDIDATES", "HEADER", "STEP_HEADER", "gather", "rows_of", "bar_lines", "paired_lines",
           "inner_trade_lines", "time_lines", "step_rows", "report"]

HEADER = ["shape", "model", "folds", "held-out Fréchet (mean)", "worst fold", "ρ_tail q5", "ρ_tail q10", "ρ_end q5",
          "ρ_end q10", "pushed Fréchet (mean)", "first step after push", "final distance", "picked by inner folds"]
ORDER = ("recover", "recover_mix", "dart_mix", "corr", "corr_joint", "dart", "esl_cv_stop", "esl_cv", "esl", "ff", "inner_prior", "shifted_mean")


RECORDED = ("ff",)  # the variants a protocol record contributes (recorded held-out Fréchet only)
CANDIDATES = ("recover", "recover_mix", "dart_mix", "dart")  # the recipes the bar is printed for


def _is_protocol(rec: dict) -> bool:
    return bool(rec) and all(isinstance(v, dict) and "frechet_mean" in v and "model" in v for v in rec.values())


def _recorded(records, shapes, seed: int = 0) -> dict[tuple[str, str, int], float]:
    """``{(variant, shape, fold): held-out Fréchet}`` of the protocol records' :data:`RECORDED` runs on
    ``shapes`` (seed ``seed``); two records that disagree on one of these runs are refused."""
    out: dict[tuple[str, str, int], float] = {}
    for rec in records:
        for key, m in rec.items() if _is_protocol(rec) else ():
            if m["model"] in RECORDED and m["shape"] in shapes and m.get("protocol") == "heldout" and m.get("seed") == seed:
                k, v = (m["model"], m["shape"], int(m["fold"])), float(m["frechet_mean"])
                if out.get(k, v) != v:
                    raise RunFileError(f"run {key}: two protocol records hold it with different values")
                out[k] = v
    return out


def gather(records: list[dict[str, Any]]) -> dict[str, dict[str, dict[int, dict]]]:
    """``{shape: {model: {fold: held-out scores (+ "pick")}}}`` of study and pipeline-run records, and
    the recorded Fréchet of protocol records on the study's shapes and the folds no scored run covers
    (``{"frechet", "recorded": True}``)."""
    out: dict[str, dict[str, dict[int, dict]]] = {}
    for rec in records:
        if _is_rescore(rec) or _is_protocol(rec):
            continue
        if "folds" in rec:
            for k, f in rec["folds"].items():
                for name, r in f["recipes"].items():
                    out.setdefault(rec["shape"], {}).setdefault(name, {})[int(k)] = {
                        **r["heldout"], "pick": f"{r['setting']} λ {r['ridge']:g}"}
                for name, r in f["templates"].items():
                    out.setdefault(rec["shape"], {}).setdefault(name, {})[int(k)] = r
        elif "runs" in rec:
            for r in rec["runs"].values():
                out.setdefault(r["shape"], {}).setdefault(r["variant"], {})[int(r["fold"])] = r["heldout"]
        else:
            raise RunFileError("not a recovery record: it holds neither 'folds' nor 'runs'")
    for (model, shape, k), f in _recorded(records, set(out)).items():
        if k not in out[shape].get(model, {}):
            out[shape].setdefault(model, {})[k] = {"frechet": f, "recorded": True}
    return out


def _summary(by_fold: dict[int, dict]) -> dict[str, Any]:
    f = [r["frechet"] for r in by_fold.values()]
    worst = max(by_fold, key=lambda k: by_fold[k]["frechet"])
    if any(r.get("recorded") for r in by_fold.values()):  # recorded Fréchet only
        return {"n": len(f), "frechet": float(np.mean(f)), "worst": (by_fold[worst]["frechet"], worst), "recorded": True}
    pooled = lambda q, key: float(np.median([v for r in by_fold.values() for v in r[q][key]]))
    return {"n": len(f), "frechet": float(np.mean(f)), "worst": (by_fold[worst]["frechet"], worst),
            "rho_tail_q5": pooled("q5", "rho_tail"), "rho_tail_q10": pooled("q10", "rho_tail"),
            "rho_end_q5": pooled("q5", "rho_end"), "rho_end_q10": pooled("q10", "rho_end"),
            "pushed": float(np.mean([v for r in by_fold.values() for q in ("q5", "q10") for v in r[q]["pushed_frechet"]])),
            "final": float(np.mean([r["convergence"]["final_distance_mean"] for r in by_fold.values()])),
            "first": (float(np.median([v for r in by_fold.values() for q in ("q5", "q10") for v in r[q]["first_step"]]))
                      if all("first_step" in r["q5"] for r in by_fold.values()) else None),
            "picks": Counter(r["pick"] for r in by_fold.values() if "pick" in r)}


def rows_of(table: dict[str, dict[str, dict[int, dict]]]) -> list[list[str]]:
    rows = []
    for shape in sorted(table):
        for model in sorted(table[shape], key=lambda m: ORDER.index(m) if m in ORDER else len(ORDER)):
            s = _summary(table[shape][model])
            if s.get("recorded"):
                rows.append([shape, model, str(s["n"]), f"{s['frechet']:.2f}", f"{s['worst'][0]:.2f} (fold {s['worst'][1]})",
                             *["–"] * 7, "recorded (protocol record, no pushes)"])
                continue
            picks = ", ".join(f"{p} ×{n}" for p, n in s["picks"].most_common()) or "–"
            rows.append([shape, model, str(s["n"]), f"{s['frechet']:.2f}", f"{s['worst'][0]:.2f} (fold {s['worst'][1]})",
                         f"{s['rho_tail_q5']:.2f}", f"{s['rho_tail_q10']:.2f}", f"{s['rho_end_q5']:.2f}",
                         f"{s['rho_end_q10']:.2f}", f"{s['pushed']:.2f}",
                         "–" if s["first"] is None else f"{s['first']:.2f}", f"{s['final']:.2f}", picks])
    return rows


def bar_lines(table, model: str = "recover") -> list[str]:
    """The question's bar for ``model`` on each shape, against the shifted mean and FF on the same folds."""
    lines = []
    for shape in sorted(table):
        if model not in table[shape]:
            continue
        mine = table[shape][model]
        s = _summary(mine)
        parts = [f"ρ_tail {s['rho_tail_q5']:.2f} / {s['rho_tail_q10']:.2f} (≤ 0.2: "
                 f"{'yes' if max(s['rho_tail_q5'], s['rho_tail_q10']) <= 0.2 else 'no'})"]
        for ref, factor in (("shifted_mean", 0.9), ("ff", 1.0)):
            common = sorted(set(mine) & set(table[shape].get(ref, {})))
            if common:
                a = np.mean([mine[k]["frechet"] for k in common])
                b = factor * np.mean([table[shape][ref][k]["frechet"] for k in common])
                label = ref + (" (recorded)" if any(table[shape][ref][k].get("recorded") for k in common) else "")
                parts.append(f"Fréchet {a:.2f} vs {factor:g} × {label} {b:.2f} on {len(common)} folds "
                             f"({'yes' if a <= b else 'no'})")
        parts.append(f"final distance {s['final']:.2f} (≤ 1: {'yes' if s['final'] <= 1 else 'no'})")
        lines.append(f"{shape}, {model}: " + "; ".join(parts))
    return lines


def paired_lines(table, reference: str = "inner_prior", models=("dart_mix", "dart", "recover", "esl_cv")) -> list[str]:
    """Per model, paired with ``reference`` fold by fold on every (shape, fold) both scored: the mean
    difference ``model − reference`` of the held-out Fréchet and of the pushed Fréchet (each fold's mean
    over directions and both push times), with percentile-bootstrap 95% CIs over those folds
    (:func:`esl_mjx.sim.paired.paired_difference`) and the folds where the model is below. Folds of one
    shape share their demos, so the CI is narrower than one over shapes would be."""
    from esl_mjx.sim.paired import paired_difference

    pushed = lambda r: float(np.mean([v for q in ("q5", "q10") for v in r[q]["pushed_frechet"]]))
    lines = []
    for m in models:
        pairs = [(t[m][k], t[reference][k]) for t in table.values() if m in t and reference in t
                 for k in sorted(set(t[m]) & set(t[reference])) if not t[m][k].get("recorded")]
        if not pairs:
            continue
        parts = []
        for what, get in (("held-out Fréchet", lambda r: r["frechet"]), ("pushed Fréchet", pushed)):
            d = paired_difference([get(b) for _, b in pairs], [get(a) for a, _ in pairs])
            lo, hi = d["ci"]
            parts.append(f"{what} {d['other_mean']:.2f} vs {d['base_mean']:.2f}: {d['diff']:+.2f} [{lo:+.2f}, {hi:+.2f}], "
                         f"below on {d['other_better']} of {d['n']}")
        lines.append(f"{m} − {reference}, {len(pairs)} folds of {', '.join(sorted(s for s, t in table.items() if m in t))}: "
                     + "; ".join(parts))
    return lines


def inner_trade_lines(records: list[dict[str, Any]], recipe: str = "recover") -> list[str]:
    """Per shape and outer fold, from the inner folds alone: the best mean inner Fréchet of ``esl_cv``'s
    candidates, of ``recipe``'s, and of ``recipe``'s candidates whose inner ρ_tail is ≤ 0.2 at both push
    times (``–``: none is)."""
    from studies.recovery.recipes import LAMBDAS, RECIPES, RHO_BAR

    lines = []
    for rec in filter(_is_study, records):
        cells = []
        for k, f in sorted(rec["folds"].items()):
            if not set(RECIPES[recipe][0]) <= set(f.get("inner", {})):
                continue
            cands = [f["inner"][n][str(lam)] for n in RECIPES[recipe][0] for lam in LAMBDAS]
            ok = [c["frechet_mean"] for c in cands if max(c["rho_tail_q5"], c["rho_tail_q10"]) <= RHO_BAR]
            cv = min(f["inner"]["plain21"][str(lam)]["frechet_mean"] for lam in LAMBDAS)
            best = min(c["frechet_mean"] for c in cands)
            cells.append(f"fold {k} {cv:.2f} / {best:.2f} / " + (f"{min(ok):.2f}" if ok else "–"))
        if not cells:
            continue
        lines.append(f"{rec['shape']}, inner Fréchet (esl_cv best / {recipe} best / {recipe} best with ρ ≤ {RHO_BAR:g}): "
                     + "; ".join(cells))
    return lines


def time_lines(records) -> list[str]:
    """Per study record: its folds, the seconds they took (summed over folds, every extension included) and the
    device of its first run (a record extended later names only that one)."""
    return [f"{rec['shape']}: {len(rec['folds'])} folds, {sum(f.get('seconds', 0.0) for f in rec['folds'].values()):.0f} s "
            f"(first run on {rec.get('device', '?')})" for rec in filter(_is_study, records)]


def _is_study(rec: dict) -> bool:
    """A ``run`` record (not a rescore, a pipeline-run or a protocol record)."""
    return "folds" in rec and not _is_rescore(rec) and not _is_protocol(rec)


def _is_rescore(rec: dict) -> bool:
    folds = rec.get("folds") if isinstance(rec.get("folds"), dict) else {}
    return bool(folds) and "recipes" not in next(iter(folds.values()))


STEP_HEADER = ["shape", "recipe", "folds", "held-out Fréchet (refit)", "first step after push, q5", "q10",
               "unpushed drawing's largest step", "its median step"]


def step_rows(records: list[dict[str, Any]]) -> list[list[str]]:
    """Rows of the refitted picks (``rescore`` records): where the first point after a push lands."""
    rows = []
    for rec in records:
        if not _is_rescore(rec):
            continue
        recipes = sorted({r for f in rec["folds"].values() for r in f})
        for recipe in recipes:
            fs = [f[recipe] for f in rec["folds"].values() if recipe in f]
            med = lambda q: float(np.median([v for f in fs for v in f[q]["first_step"]]))
            rows.append([rec["shape"], recipe, str(len(fs)), f"{np.mean([f['frechet'] for f in fs]):.2f}",
                         f"{med('q5'):.2f}", f"{med('q10'):.2f}", f"{np.median([f['max_step'] for f in fs]):.2f}",
                         f"{np.median([f.get('median_step', np.nan) for f in fs]):.2f}"])
    return rows


def report(records: list[dict[str, Any]]) -> str:
    table = gather(records)
    bars = [line for m in CANDIDATES for line in bar_lines(table, m)]
    parts = [markdown_table(HEADER, rows_of(table)), "\n".join(bars), "\n".join(paired_lines(table)),
             "\n".join(inner_trade_lines(records)), "\n".join(time_lines(records))] if table else []
    text = "\n\n".join(p for p in parts if p)
    steps = step_rows(records)
    if steps:
        text += ("\n\n" if text else "") + markdown_table(STEP_HEADER, steps)
    return text
