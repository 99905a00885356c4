"""Table 2 on both protocols (the paper's: the training demos; held out: leave one demo out), from
small per-run records.

:func:`gather_runs` reduces every run of a sweep folder (one train-protocol run or one held-out
fold each) to :data:`RUN_KEYS`; the gathered JSON files are committed under ``docs/data/multitask/``
and :func:`protocols_text` prints the table from them (``eval.table_multi --data``): each model on
the train protocol (mean ± std over seeds), held out (mean over folds, std over seeds), its worst
fold, the held-out runs on their own training demos, the BPTT steps, and the multi-task bar. With a
floor file (``python -m studies.heldout_floor --out``) the held-out table also has the no-model start predictors
of :mod:`esl_mjx.report.heldout_floor` on the same folds (:func:`prior_rows`): a multi-task fold's
score is the mean over its shapes of each shape's held-out demo, and so is theirs.

>>> recs = [{"model": "ff", "seed": 0, "protocol": "heldout", "fold": k, "frechet_mean": v, "set": "paper"}
...         for k, v in enumerate((3.0, 5.0))]
>>> protocol_rows(recs)[3][:5]
['FF', '4.62', 'not run', '4.00 ± 1.00 (2 runs, 1 seed)', '5.00']
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.report.heldout_floor import INNER_PRIOR
from esl_mjx.report.multitask_table import PAPER_TABLE2, markdown_table
from esl_mjx.run.run_dir import METRICS, read_json

__all__ = ["RUN_KEYS", "PROTOCOL_HEADER", "PRIOR_ROWS", "gather_runs", "read_gathered", "protocol_rows", "prior_rows",
           "protocols_text"]

# what a gathered record keeps of a run's metrics.json (esl_mjx.multitask.pipeline): the choices with their
# scores (ridge_selection: every λ per inner fold, for the chosen reservoir) as well as the results
RUN_KEYS = ("model", "seed", "protocol", "fold", "frechet_mean", "training_demos_frechet_mean", "warm_start_frechet",
            "warm_start_scored_frechet", "ridge", "ridge_selection", "reservoir", "reservoir_selection", "bptt",
            "bptt_steps", "lr_peak", "latency_ms", "train_seconds", "device", "per_shape", "push")
_ROWS = (("esl", "ESL (warm start + BPTT)"), ("esl_ws", "ESL warm start (0 BPTT steps)"), ("esn", "ESN"),
         ("ff", "FF"), ("ff_ens", "FF + Ensemble"))
# the no-model rows a floor file adds (esl_mjx.report.heldout_floor's names)
PRIOR_ROWS = ((INNER_PRIOR, "no model: start predictor chosen by inner folds"),
              ("shifted_mean", "no model: mean demo moved to the start"))
PROTOCOL_HEADER = ["model", "paper", "train protocol (seeds)", "held-out (runs)", "worst fold",
                   "held-out runs on their training demos", "BPTT steps (median: held out / train)", "latency (ms)"]


def _shape_set(shapes: list[str]) -> str:
    return {tuple(lasa.PAPER_SHAPES): "paper", tuple(lasa.SHAPES): "all"}.get(tuple(shapes), ",".join(shapes))


def gather_runs(runs: str | os.PathLike) -> list[dict]:
    """One small record (:data:`RUN_KEYS` and ``set``) per run of one training set under ``runs``: a
    train-protocol run, or one held-out fold (the folds of a 7-fold folder, not their mean)."""
    runs = pathlib.Path(runs)
    if not runs.is_dir():
        raise InvalidConfigError(f"--gather {str(runs)!r} is not a folder")
    out = []
    for path in sorted(runs.rglob(METRICS)):
        m = read_json(path)
        if m.get("protocol") == "heldout" and m.get("fold") is None:
            continue  # a 7-fold mean: its folds are gathered one by one
        out.append({**{k: m.get(k) for k in RUN_KEYS}, "set": _shape_set(m["shapes"]),
                    "dir": str(path.parent.relative_to(runs))})
    return out


def read_gathered(paths) -> list[dict]:
    """The records of gathered JSON files (``{"runs": [...]}`` each, or a list). ``FILE:esl,esn`` keeps only
    those models' runs of ``FILE``, so that files which overlap in some models can still be combined (the
    same folds run on two devices, say). The same run (model, shapes, protocol, fold, seed) in two files
    is refused: a table would count it twice.

    >>> import json, tempfile
    >>> rec = {"model": "ff", "set": "paper", "protocol": "heldout", "fold": 0, "seed": 0}
    >>> d = tempfile.mkdtemp()
    >>> for name, runs in (("a", [rec, {**rec, "model": "esl"}]), ("b", [rec])):
    ...     _ = pathlib.Path(d, name + ".json").write_text(json.dumps({"runs": runs}))
    >>> read_gathered([pathlib.Path(d, "a.json"), pathlib.Path(d, "b.json")])
    Traceback (most recent call last):
    ...
    esl_mjx.errors.InvalidConfigError: run ff paper heldout fold 0 seed 0 is in both ...a.json and ...b.json
    >>> [r["model"] for r in read_gathered([f"{d}/a.json:esl", f"{d}/b.json"])]
    ['esl', 'ff']
    >>> read_gathered([f"{d}/a.json:esn"])
    Traceback (most recent call last):
    ...
    esl_mjx.errors.InvalidConfigError: ...a.json:esn: the file holds no run of esn (it holds esl, ff)
    """
    out, seen = [], {}
    for spec in paths:
        p, models = _file_and_models(spec)
        d = read_json(p)
        runs = d["runs"] if isinstance(d, dict) else d
        if models is not None:
            held = sorted({r["model"] for r in runs})
            missing = [m for m in models if m not in held]  # a misspelt model would drop its rows silently
            if missing or not models:
                raise InvalidConfigError(f"{spec}: the file holds no run of {','.join(missing) or 'no model'} "
                                         f"(it holds {', '.join(held)})")
            runs = [r for r in runs if r["model"] in models]
        for r in runs:
            key = (r["model"], r["set"], r["protocol"], r.get("fold"), r["seed"])
            if key in seen:
                model, shapes, protocol, fold, seed = key
                raise InvalidConfigError(f"run {model} {shapes} {protocol}{'' if fold is None else f' fold {fold}'} "
                                         f"seed {seed} is in both {seen[key]} and {p}")
            seen[key] = str(p)
            out.append(r)
    return out


def _file_and_models(spec) -> tuple[pathlib.Path, tuple[str, ...] | None]:
    """``FILE`` or ``FILE:model,model``: the path and the models kept (None: all)."""
    s = str(spec)
    if pathlib.Path(s).exists() or ":" not in s:
        return pathlib.Path(s), None
    path, models = s.rsplit(":", 1)
    return pathlib.Path(path), tuple(m for m in models.split(",") if m)


def _records(recs: list[dict], key: str, shape_set: str, protocol: str) -> list[tuple[int, float, float | None]]:
    """(seed, score on the scored demos, on the training demos) of every run of one table row."""
    model = "esl" if key == "esl_ws" else key
    out = []
    for r in recs:
        if r["model"] != model or r["set"] != shape_set or r["protocol"] != protocol:
            continue
        if key == "esl_ws":  # the ESL run's own warm start, scored on the same demos
            if r.get("warm_start_scored_frechet") is not None:
                out.append((r["seed"], r["warm_start_scored_frechet"], r.get("warm_start_frechet")))
        else:
            on_train = r.get("training_demos_frechet_mean", r["frechet_mean"] if protocol == "train" else None)
            out.append((r["seed"], r["frechet_mean"], on_train))
    return out


def _by_seed(rs) -> tuple[float, float, int, int]:
    """Mean over runs; std over the per-seed means (over the runs with one seed); seeds, runs."""
    seeds = sorted({s for s, _, _ in rs})
    per_seed = [np.mean([v for s, v, _ in rs if s == seed]) for seed in seeds]
    vals = [v for _, v, _ in rs]
    return float(np.mean(vals)), float(np.std(per_seed if len(seeds) > 1 else vals)), len(seeds), len(rs)


def protocol_rows(recs: list[dict], shape_set: str = "paper") -> list[list[str]]:
    """Table 2 rows on both protocols: mean ± std (std over seeds, or over folds with one seed). The paper's
    column is its Table 2, on its 10 letters: "-" for any other shape set."""
    rows = []
    for key, name in _ROWS:
        tr, ho = _records(recs, key, shape_set, "train"), _records(recs, key, shape_set, "heldout")
        cells = [name, f"{PAPER_TABLE2[key][0]:.2f}" if key in PAPER_TABLE2 and shape_set == "paper" else "-"]
        if tr:
            m, sd, n, _ = _by_seed(tr)
            cells.append(f"{m:.2f} ± {sd:.2f} ({n})")
        else:
            cells.append("not run")
        if ho:
            m, sd, n, k = _by_seed(ho)
            on_train = [t for _, _, t in ho if t is not None]
            cells += [f"{m:.2f} ± {sd:.2f} ({k} runs, {n} seed{'s' * (n > 1)})", f"{max(v for _, v, _ in ho):.2f}",
                      f"{np.mean(on_train):.2f}" if on_train else "-"]
        else:
            cells += ["not run", "-", "-"]
        model = "esl" if key == "esl_ws" else key
        own = [r for r in recs if r["model"] == model and r["set"] == shape_set]
        steps = [[r["bptt_steps"] for r in own if r["protocol"] == p and r.get("bptt_steps") is not None]
                 for p in ("heldout", "train")]
        lat = [r["latency_ms"] for r in own if r.get("latency_ms") is not None]
        cells.append("0" if key == "esl_ws" else " / ".join(f"{np.median(v):.0f}" if v else "-" for v in steps)
                     if model == "esl" else "-")
        cells.append(f"{np.median(lat):.2f}" if lat else "-")
        rows.append(cells)
    return rows


def _heldout_folds(recs: list[dict], shape_set: str) -> list[int]:
    return sorted({r["fold"] for r in recs if r["set"] == shape_set and r["protocol"] == "heldout"})


def _fold_means(floor: dict, shapes, name: str, folds: list[int]) -> list[float]:
    """Per fold, the mean over ``shapes`` of predictor ``name``'s held-out score in ``floor``."""
    return [float(np.mean([floor[s][name]["per_fold"][k] for s in shapes])) for k in folds]


def prior_rows(floor: dict, shape_set: str, folds: list[int]) -> list[list[str]]:
    """Held-out rows of the no-model predictors :data:`PRIOR_ROWS` on ``folds``: per fold the mean over
    the set's shapes of ``floor[shape][name]["per_fold"][fold]``, then the mean and the worst over folds.

    >>> floor = {s: {n: {"per_fold": [1.0, 2.0, 3.0]} for n, _ in PRIOR_ROWS} for s in ("CShape", "LShape")}
    >>> floor["LShape"][INNER_PRIOR]["per_fold"] = [3.0, 4.0, 5.0]
    >>> prior_rows(floor, "CShape,LShape", [0, 2])[0][3:5]  # folds 0 and 2: (1 + 3) / 2 = 2, (3 + 5) / 2 = 4
    ['3.00 ± 1.00 (2 folds, no seed)', '4.00']
    """
    shapes = lasa.resolve_shapes(shape_set)
    missing = [s for s in shapes if s not in floor]
    if missing:
        raise InvalidConfigError(f"--floor has no shape {missing[0]!r} (of the set {shape_set!r})")
    rows = []
    for name, label in PRIOR_ROWS:
        per_fold = _fold_means(floor, shapes, name, folds)
        rows.append([label, "-", "-", f"{np.mean(per_fold):.2f} ± {np.std(per_fold):.2f} ({len(folds)} folds, no seed)",
                     f"{max(per_fold):.2f}", "-", "-", "-"])
    return rows


def _bar(recs: list[dict], shape_set: str) -> str:
    """The multi-task held-out bar: ESL below FF and below its own warm start."""
    esl, ws, ff = (_records(recs, k, shape_set, "heldout") for k in ("esl", "esl_ws", "ff"))
    if not (esl and ws and ff):
        return "Bar (held-out ESL below held-out FF and below its warm start): not all three held-out rows run."
    e, w, f = (_by_seed(r)[0] for r in (esl, ws, ff))
    ok = e < f and e < w
    return (f"Bar: held-out ESL {e:.2f} vs FF {f:.2f} and its warm start {w:.2f}: "
            + ("**met**." if ok else f"**not met** (below FF: {e < f}; below its warm start: {e < w})."))


def _prior_line(recs: list[dict], shape_set: str, floor: dict) -> str:
    """The held-out ESL (per fold, the mean over its seeds) against the deployable no-model predictor."""
    runs = [r for r in recs if r["model"] == "esl" and r["set"] == shape_set and r["protocol"] == "heldout"]
    if not runs:
        return ""
    folds = sorted({r["fold"] for r in runs})
    esl = [float(np.mean([r["frechet_mean"] for r in runs if r["fold"] == k])) for k in folds]
    prior = _fold_means(floor, lasa.resolve_shapes(shape_set), INNER_PRIOR, folds)
    below = sum(e < p for e, p in zip(esl, prior))
    return (f"\nHeld-out ESL {np.mean(esl):.2f} vs {INNER_PRIOR} (no model) {np.mean(prior):.2f} on the ESL's "
            f"{len(folds)} folds: ESL lower on {below} of {len(folds)}.")


def protocols_text(recs: list[dict], floor: dict | None = None) -> str:
    """Table 2 on both protocols for every shape set in ``recs`` (what ``eval.table_multi --data`` prints);
    with ``floor`` (a ``studies.heldout_floor`` file) the no-model rows on the held-out folds as well."""
    parts = []
    for shape_set in sorted({r["set"] for r in recs}, key=lambda s: (s != "paper", s)):
        devices = sorted({r["device"] for r in recs if r["set"] == shape_set and r.get("device")})
        rows, folds, line = protocol_rows(recs, shape_set), _heldout_folds(recs, shape_set), ""
        if floor is not None and folds:
            rows += prior_rows(floor, shape_set, folds)
            line = _prior_line(recs, shape_set, floor)
        parts.append(f"Table 2, {shape_set} shapes (device: {', '.join(devices) or '?'}; Fréchet, dataset units)\n"
                     + markdown_table(PROTOCOL_HEADER, rows) + "\n" + _bar(recs, shape_set) + line)
    return "\n\n".join(parts)
