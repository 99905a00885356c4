"""Tables of ``eval.sim`` files (``sim_eval.json``) for ``docs/results/sim.md``, printed from the files alone.

:func:`pooled_rows`: per (model label, sigma), every file's entry of that label pooled (one file per
seed, or evaluations with other noise keys): the mean Fréchet over the scored arms, the arms that
left the board, the mean over those that stayed on it, and the per-seed means (a seed met in several
files: the mean over all its arms). :func:`paired_rows`: ``other - base`` on the same arms (the
bootstrap of :func:`esl_mjx.sim.paired.paired_difference`, the order of the files as
``eval.paired`` concatenates them), each sigma over the files that have it, with the per-seed
means pooled over those files and how many seeds ``other`` is lower on.

>>> lv = lambda f, on: dict(frechet=f, on_board=on, frechet_mean=sum(f) / len(f), frechet_seed_means=[f[0], f[1]],
...                         frechet_on_board_mean=None, arms=2, diverged_arms=0, unreachable_arms=on.count(False))
>>> r = {"A": {"seeds": [0, 1], "0": lv([1.0, 3.0], [True, False])}}
>>> pooled_rows([r, r])[0]["mean"], pooled_rows([r, r])[0]["seed_means"], pooled_rows([r, r])[0]["off_board"]
(2.0, [(0, 1.0), (1, 3.0)], 2)
"""

from __future__ import annotations


import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.paired import entry_levels, paired_difference

__all__ = ["pooled_rows", "paired_rows", "format_pooled", "format_paired"]


def _seed_arms(entry: dict, lv: dict, what: str) -> list[tuple[int, np.ndarray]]:
    """``(seed, per-arm Fréchet)`` of each run of an entry (``eval.sim`` concatenates equal runs in order)."""
    fr, seeds = np.asarray(lv["frechet"], np.float64), entry["seeds"]
    if len(fr) % len(seeds):
        raise InvalidConfigError(f"{what}: {len(fr)} arms do not split over {len(seeds)} seeds")
    return list(zip(seeds, np.split(fr, len(seeds))))


def _seed_means(parts: list[tuple[dict, dict]]) -> list[tuple[int, float]]:
    """Per seed, the mean over its arms in every part (arm-weighted over files)."""
    total: dict[int, list[float]] = {}
    for entry, lv in parts:
        arms = lv.get("arms")
        per_run = arms / len(entry["seeds"]) if arms else 1.0
        for s, m in zip(entry["seeds"], lv["frechet_seed_means"]):
            if m is not None:
                t = total.setdefault(s, [0.0, 0.0])
                t[0], t[1] = t[0] + m * per_run, t[1] + per_run
    return [(s, t[0] / t[1]) for s, t in sorted(total.items())]


def pooled_rows(results: list[dict]) -> list[dict]:
    """One row per (label, sigma) over the ``results`` of several files (labels in first-seen order)."""
    parts: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    for res in results:
        for label, entry in res.items():
            for sigma in entry_levels(entry):
                parts.setdefault((label, sigma), []).append((entry, entry[sigma]))
    rows = []
    for (label, sigma), ps in parts.items():
        arms = [lv.get("arms") for _, lv in ps]
        scored = [(a or 0) - lv.get("diverged_arms", 0) for a, (_, lv) in zip(arms, ps)]
        means = [lv["frechet_mean"] for _, lv in ps]
        ok = [(m, n) for m, n in zip(means, scored) if m is not None and n > 0]
        mean = sum(m * n for m, n in ok) / sum(n for _, n in ok) if ok else None
        on = [(lv.get("frechet_on_board_mean"), a - lv.get("diverged_arms", 0) - lv.get("unreachable_arms", 0))
              for a, (_, lv) in zip(arms, ps) if a is not None]
        on = [(m, n) for m, n in on if m is not None and n > 0]
        rows.append(dict(label=label, sigma=sigma, files=len(ps),
                         arms=sum(arms) if None not in arms else None, mean=mean,
                         off_board=sum(lv.get("unreachable_arms", 0) for _, lv in ps),
                         diverged=sum(lv.get("diverged_arms", 0) for _, lv in ps),
                         on_board_mean=sum(m * n for m, n in on) / sum(n for _, n in on) if on else None,
                         seed_means=_seed_means(ps)))
    return rows


def paired_rows(results: list[dict], base: str, other: str, sigmas: list[str] | None = None,
                resamples: int = 20000, seed: int = 0) -> list[dict]:
    """``other - base`` per sigma (default: every sigma of ``base`` in any file), over the files that have it."""
    for i, res in enumerate(results):
        for label in (base, other):
            if label not in res:
                raise InvalidConfigError(f"file {i + 1} has no model {label!r}; it has {sorted(res)}")
    if sigmas is None:
        sigmas = list(dict.fromkeys(s for res in results for s in entry_levels(res[base])))
    rows = []
    for sigma in sigmas:
        a, b, oa, ob, seeds, used = [], [], [], [], {}, 0
        for i, res in enumerate(results):
            if sigma not in res[base] or sigma not in res[other]:
                continue
            la, lb = res[base][sigma], res[other][sigma]
            if "frechet" not in la or "frechet" not in lb or la["diverged_arms"] or lb["diverged_arms"] \
                    or len(la["frechet"]) != len(lb["frechet"]) or res[base]["seeds"] != res[other]["seeds"]:
                raise InvalidConfigError(f"file {i + 1}: {base!r} and {other!r} at sigma {sigma} do not pair arm "
                                         "for arm (per-arm scores, same seeds, no diverged arms needed)")
            used += 1
            a.append(la["frechet"]), b.append(lb["frechet"]), oa.append(la["on_board"]), ob.append(lb["on_board"])
            for (s, fa), (_, fb) in zip(_seed_arms(res[base], la, base), _seed_arms(res[other], lb, other)):
                seeds.setdefault(s, ([], []))
                seeds[s][0].append(fa), seeds[s][1].append(fb)
        if not a:
            raise InvalidConfigError(f"no file has sigma {sigma!r} for both {base!r} and {other!r}")
        a, b = np.concatenate(a), np.concatenate(b)
        oa, ob = np.concatenate(oa).astype(bool), np.concatenate(ob).astype(bool)
        per_seed = [(s, float(np.concatenate(x).mean()), float(np.concatenate(y).mean()))
                    for s, (x, y) in sorted(seeds.items())]
        both = oa & ob
        rows.append(dict(sigma=sigma, files=used,
                         r=paired_difference(a, b, resamples, seed), per_seed=per_seed,
                         seeds_lower=sum(y < x for _, x, y in per_seed),
                         off_board=(int((~oa).sum()), int((~ob).sum())), both_on=int(both.sum()),
                         both_on_means=(float(a[both].mean()), float(b[both].mean())) if both.any() else None))
    return rows


def _f(x) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def format_pooled(rows: list[dict]) -> str:
    """The Markdown table of :func:`pooled_rows`."""
    out = ["| model | σ (rad) | files | arms | mean Fréchet | off board | diverged | on-board mean | per seed |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = ", ".join(f"{s}: {m:.2f}" for s, m in r["seed_means"]) or "n/a"
        arms = "n/a" if r["arms"] is None else r["arms"]
        out.append(f"| {r['label']} | {r['sigma']} | {r['files']} | {arms} | {_f(r['mean'])} | {r['off_board']} | "
                   f"{r['diverged']} | {_f(r['on_board_mean'])} | {seeds} |")
    return "\n".join(out)


def format_paired(rows: list[dict], base: str, other: str) -> str:
    """The Markdown table of :func:`paired_rows`."""
    out = [f"base = {base}, other = {other}; diff = other − base (negative: other better)", "",
           ("| σ (rad) | files | arms | base | other | diff | 95% CI | seeds lower | per seed, base → other | "
            "off board, base / other | on board under both: arms, base / other |"),
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        r = row["r"]
        seeds = ", ".join(f"{s}: {x:.2f} → {y:.2f}" for s, x, y in row["per_seed"])
        both = "n/a" if row["both_on_means"] is None else "{:.2f} / {:.2f}".format(*row["both_on_means"])
        out.append(f"| {row['sigma']} | {row['files']} | {r['n']} | {r['base_mean']:.2f} | {r['other_mean']:.2f} | "
                   f"{r['diff']:+.2f} | [{r['ci'][0]:+.2f}, {r['ci'][1]:+.2f}] | {row['seeds_lower']} of "
                   f"{len(row['per_seed'])} | {seeds} | {row['off_board'][0]} / {row['off_board'][1]} | "
                   f"{row['both_on']}: {both} |")
    return "\n".join(out)
