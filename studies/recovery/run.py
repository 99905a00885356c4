"""The study's runs: every registered recipe on held-out folds (inner-fold choice, then the held-out
demo scored), the no-model templates beside them, and pipeline-trained runs (the table's ``esl``, FF)
scored the same way.

Per outer fold: for each setting of :data:`~studies.recovery.recipes.SETTINGS` the six inner-fold
readouts and the outer readout at every λ (:func:`~studies.recovery.fit.setting_readouts`), each
inner readout drawing its left-out training demo clean and pushed; each recipe then picks its
(setting, λ) from those inner scores alone, and only the pick draws the held-out demo.
"""

from __future__ import annotations

import pathlib
import time
from typing import Any

import numpy as np

from esl_mjx.data import lasa
from esl_mjx.learn.evaluation import device_name
from esl_mjx.learn.push import template_policy
from esl_mjx.learn.start_predictors import choose_start_predictor, start_predictions
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import read_json

from studies.recovery.fit import OuterFold, setting_readouts, with_readout
from studies.recovery.recipes import LAMBDAS, RECIPES, SETTINGS, choose
from studies.recovery.score import Scorer

__all__ = ["needed_settings", "inner_scores", "run_fold", "run_shape", "rescore_picks", "score_runs"]


def inner_scores(fold: OuterFold, scorer: Scorer, readouts: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``{str(λ): {"frechet_mean", "frechet_per_fold", "rho_tail_q5", "rho_tail_q10"}}`` of one setting:
    inner fold j's readout draws training demo j (ρ: the median over inner folds × directions)."""
    out = {}
    for lam in LAMBDAS:
        fr, rho = [], {q: [] for q in scorer.after}
        for j, (w, b) in enumerate(readouts["inner"][lam]):
            r = scorer.inner(with_readout(fold.params, w, b), fold.train_pos[j])
            fr.append(r["frechet"])
            for q in scorer.after:
                rho[q] += r[f"rho_tail_q{q}"]
        out[str(lam)] = {"frechet_mean": float(np.mean(fr)), "frechet_per_fold": fr,
                         **{f"rho_tail_q{q}": float(np.median(v)) for q, v in rho.items()}}
    return out


def needed_settings(recipes) -> list[str]:
    """The settings that ``recipes`` choose among, in :data:`SETTINGS` order.

    >>> needed_settings(["esl_cv", "dart"])
    ['plain21', 'dart_s0.05', 'dart_s0.1', 'dart_s0.2']
    """
    names = {s for r in recipes for s in RECIPES[r][0]}
    return [s for s in SETTINGS if s in names]


def run_fold(shape: str, k: int, seed: int = 0, n_nodes: int | None = None, scorer: Scorer | None = None,
             template: tuple | None = None, log=print, existing: dict | None = None,
             recipes=None) -> tuple[dict[str, Any], Scorer, tuple]:
    """One outer fold: inner scores of every setting that ``recipes`` (default: all registered) choose
    among, each recipe's pick and its held-out scores, the templates' held-out scores. Returns the record
    and the scorers (reused by the next fold: same structure). ``existing`` (this fold's record of an
    earlier run) is extended: only the settings it lacks are fitted, only the recipes it lacks pick (a
    pick of a setting fitted earlier is refitted to draw the held-out demo)."""
    t0 = time.perf_counter()
    wanted = list(recipes or RECIPES)
    fold = OuterFold(shape, k, seed, n_nodes)
    scorer = scorer or Scorer(fold.policy)
    old = existing or {"inner": {}, "recipes": {}, "rows_per_demo": {}, "seconds": 0.0}
    inner, rows, outer = dict(old["inner"]), dict(old["rows_per_demo"]), {}
    for name in needed_settings(wanted):
        if name in inner:
            continue
        r = setting_readouts(fold, SETTINGS[name])
        inner[name], outer[name], rows[name] = inner_scores(fold, scorer, r), r["outer"], r["rows"]
        best = min(inner[name].values(), key=lambda v: v["frechet_mean"])
        log(f"  {shape} fold {k} {name}: inner F {best['frechet_mean']:.3f} "
            f"rho {best['rho_tail_q5']:.2f}/{best['rho_tail_q10']:.2f} ({time.perf_counter() - t0:.0f} s)")
    recipes = {r: v for r, v in old["recipes"].items()  # older picks of the wanted recipes: rescored
               if r not in wanted or "first_step" in v["heldout"]["q5"]}
    for recipe in wanted:
        if recipe in recipes:
            continue
        settings, rule = RECIPES[recipe]
        s, lam, score = choose(inner, settings, rule)
        if s not in outer or lam not in outer[s]:  # a pick of a setting fitted by an earlier run: that λ only
            outer.setdefault(s, {}).update(setting_readouts(fold, SETTINGS[s], inner_folds=False, lams=(lam,))["outer"])
        recipes[recipe] = {"setting": s, "ridge": lam, "inner_score": score,
                           "heldout": scorer.heldout(with_readout(fold.params, *outer[s][lam]), fold.demo)}
    if template is None:
        first = start_predictions(fold.train_pos, fold.demo[0])["shifted_mean"]
        template = template_policy(first)
        template = (template[0], Scorer(template[0]))
    if "templates" in old and "first_step" in old["templates"]["shifted_mean"]["q5"]:
        templates = old["templates"]
    else:
        preds = start_predictions(fold.train_pos, fold.demo[0])
        prior = choose_start_predictor(fold.train_pos)
        curve = lambda name: {"curve": np.asarray(preds[name], np.float32)}
        templates = {"shifted_mean": template[1].heldout(curve("shifted_mean"), fold.demo),
                     "inner_prior": {"predictor": prior, **template[1].heldout(curve(prior), fold.demo)}}
    rec = {"fold": k, "train_demos": list(fold.train_idx), "scale": float(fold.norm.scale), "rows_per_demo": rows,
           "inner": inner, "recipes": recipes, "templates": templates,
           "seconds": old["seconds"] + time.perf_counter() - t0}
    return rec, scorer, template


def run_shape(shape: str, folds, out: pathlib.Path, seed: int = 0, n_nodes: int | None = None, log=print,
              recipes=None) -> dict:
    """Every fold of ``folds`` in turn, ``recipes`` (default: all registered) and the settings they need,
    the record rewritten after each fold (a cut run keeps what finished; a rerun skips the folds already
    in ``out`` and extends those that lack a setting or a recipe)."""
    wanted = list(recipes or RECIPES)
    name = lasa.load(shape).name
    record = read_json(out) if out.is_file() else {"shape": name, "seed": seed, "n_nodes": n_nodes or 5000,
                                                     "device": device_name(), "folds": {}}
    scorer = template = None
    for k in folds:
        old = record["folds"].get(str(k))
        if (old is not None and set(needed_settings(wanted)) <= set(old["inner"]) and set(wanted) <= set(old["recipes"])
                and all("first_step" in old["recipes"][r]["heldout"]["q5"] for r in wanted)):
            continue
        rec, scorer, template = run_fold(shape, k, seed, n_nodes, scorer, template, log, old, wanted)
        record["folds"][str(k)] = rec
        write_json(out, record)
        r = rec["recipes"][wanted[-1]]
        log(f"{name} fold {k}: {wanted[-1]} -> {r['setting']} λ {r['ridge']:g}: held-out F {r['heldout']['frechet']:.3f}, "
            f"rho q5 {np.median(r['heldout']['q5']['rho_tail']):.2f} q10 {np.median(r['heldout']['q10']['rho_tail']):.2f} "
            f"({rec['seconds']:.0f} s)")
    return record


def rescore_picks(record: dict, folds, recipes, out: pathlib.Path, log=print) -> dict:
    """The held-out scores of ``recipes``' picks on ``folds`` of a ``run`` record, refitted (the pick's
    setting and λ on the fold's six training demos) and scored anew by :meth:`Scorer.heldout` (first
    step after a push included): ``{"shape", "device", "folds": {k: {recipe: scores}}}``."""
    res = read_json(out) if out.is_file() else {"shape": record["shape"], "device": device_name(), "folds": {}}
    scorer = None
    for k in folds:
        rec = record["folds"][str(k)]["recipes"]
        fold = OuterFold(record["shape"], k, record["seed"], record.get("n_nodes"))
        scorer = scorer or Scorer(fold.policy)
        done = res["folds"].setdefault(str(k), {})
        for recipe in recipes:
            if recipe in done:
                continue
            s, lam = rec[recipe]["setting"], rec[recipe]["ridge"]
            w, b = setting_readouts(fold, SETTINGS[s], inner_folds=False, lams=(lam,))["outer"][lam]
            done[recipe] = {"setting": s, "ridge": lam, **scorer.heldout(with_readout(fold.params, w, b), fold.demo)}
            write_json(out, res)
            log(f"{record['shape']} fold {k} {recipe} ({s} λ {lam:g}): F {done[recipe]['frechet']:.3f} "
                f"(record {rec[recipe]['heldout']['frechet']:.3f}), first step after push "
                f"{np.median(done[recipe]['q5']['first_step']):.2f} / {np.median(done[recipe]['q10']['first_step']):.2f}")
    return res


def score_runs(sweep: pathlib.Path, out: pathlib.Path, summary: dict | None = None, log=print) -> dict:
    """Pipeline-trained held-out runs of a ``train.sweep`` workdir (``summary.json`` names them), each
    restored (:func:`esl_mjx.learn.run_dir.load_policy`) and scored on its held-out demo."""
    from esl_mjx.learn.run_dir import load_policy

    summary = read_json(sweep / "summary.json") if summary is None else summary
    record = read_json(out) if out.is_file() else {"device": device_name(), "runs": {}}
    for name, m in sorted(summary.items()):
        if name in record["runs"] or m.get("fold") is None:
            continue
        policy, params, cfg = load_policy(sweep / name)
        demo = np.asarray(lasa.load(cfg.shape).pos[cfg.fold], np.float32)
        rec = Scorer(policy).heldout(params, demo)
        record["runs"][name] = {"variant": name.split("/")[0], "shape": m["shape"], "fold": cfg.fold,
                                "pipeline_frechet": m["frechet_mean"], "heldout": rec}
        write_json(out, record)
        log(f"{name}: F {rec['frechet']:.3f} (pipeline {m['frechet_mean']:.3f}) rho q5 {np.median(rec['q5']['rho_tail']):.2f}")
    return record
