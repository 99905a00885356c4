"""The arm study's report (``docs/results/sim.md``), printed from ``study.json`` and the fine-tunes' curves.

Per sigma: each label's on-board Fréchet (mean over the arms that stayed on the board), off-board
rate (left the board or diverged) and median jerk (over the arms that drew), pooled over seeds;
the paired differences ``end_to_end - X`` (X = kinematic, noise_control, ff, ff_ens) with their
seed-level bootstrap CIs (:mod:`studies.arm.bootstrap`); and the study's bar, checked:

* at sigma 0.005 and 0.01, end to end below kinematic and below noise_control on on-board Fréchet and
  on off-board rate, each CI wholly below 0;
* at sigma 0.01, the same below FF;
* the clean drawing (sigma 0) no more than 10% worse than kinematic's (on-board Fréchet means).

Where the fine-tunes' curves are given (``e2e_curves.json``, ``ff_e2e_curves.json``: the stacked
program's, one column per seed), a table says whether each trained: per seed, the validation loss at
step 0 (its starting policy), the step kept and its change, and the training loss averaged over the
first and the last ``n`` steps (:func:`curve_summary`).

The report replaces the part of its output file between :data:`BEGIN` and :data:`END` (or goes in
after the file's title, or makes the file), so the rest of ``docs/results/sim.md`` stays.

>>> curve_summary(dict(loss=[[4.0], [3.0], [2.0], [1.0]], val=[dict(step=0, loss=[2.0])],
...                    best=[dict(step=2, loss=1.5)]), n=2)
[{'seed_index': 0, 'val0': 2.0, 'kept_step': 2, 'kept_val': 1.5, 'change': -0.25, 'first': 3.5, 'last': 1.5, 'steps': 4}]
>>> label_summary(ArmScores(np.array([[1.0, 3.0, np.nan]]), np.array([[True, False, False]]), np.array([[2.0, 4.0, np.nan]])))
{'frechet_on_board': 1.0, 'off_board_rate': 0.6666666666666666, 'median_jerk': 3.0, 'arms': 3}
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from esl_mjx.run.atomic_write import write_text
from studies.arm.bootstrap import STATS, ArmScores, seed_bootstrap
from studies.arm.records import LABELS
from studies.arm.study_file import arm_scores, paired_scores

__all__ = ["BEGIN", "END", "COMPARISONS", "CURVE_FILES", "label_summary", "curve_summary", "bar_checks",
           "format_report", "write_report", "read_curves"]

BEGIN, END = "<!-- sim_study:begin (python -m studies.arm report) -->", "<!-- sim_study:end -->"
# end_to_end - each, where the study has it
COMPARISONS = ("kinematic", "noise_control", "ff", "ff_ens", "ff_end_to_end")
_BAR_BELOW = ((0.005, "kinematic"), (0.005, "noise_control"), (0.01, "kinematic"), (0.01, "noise_control"),
              (0.01, "ff"))
_NAMES = dict(frechet_on_board="on-board Fréchet", off_board_rate="off-board rate", median_jerk="median jerk")
# the fine-tune label -> the program's curve file, beside study.json
CURVE_FILES = {"end_to_end": "e2e_curves.json", "ff_end_to_end": "ff_e2e_curves.json"}


def curve_summary(curves: dict, n: int = 20) -> list[dict]:
    """Per seed (column) of a stacked fine-tune's curves: did it train.

    ``val0`` is the validation loss at step 0 (the starting policy), ``kept_step`` / ``kept_val`` the
    parameters kept, ``change = kept_val / val0 - 1``; ``first`` / ``last`` the training loss averaged
    over the first and the last ``n`` steps (fewer where the run is shorter)."""
    loss = np.asarray(curves["loss"], dtype=float)
    v0 = next((v["loss"] for v in curves["val"] if v["step"] == 0), None)
    out = []
    for i, b in enumerate(curves["best"]):
        val0 = float(v0[i]) if v0 is not None else float("nan")
        kept = b or {}
        kv = float(kept.get("loss", float("nan")))
        k = min(n, len(loss))
        out.append(dict(seed_index=i, val0=val0, kept_step=kept.get("step"), kept_val=kv, change=kv / val0 - 1,
                        first=float(loss[:k, i].mean()) if k else float("nan"),
                        last=float(loss[-k:, i].mean()) if k else float("nan"), steps=len(loss)))
    return out


def read_curves(study_path: str | os.PathLike) -> dict:
    """The fine-tunes' curve files that lie beside ``study_path``, by label."""
    from esl_mjx.run.run_dir import read_json

    d = pathlib.Path(study_path).parent
    return {label: read_json(d / f) for label, f in CURVE_FILES.items() if (d / f).is_file()}


def _curve_lines(curves: dict, study: dict) -> list[str]:
    if not curves:
        return []
    out = ["The fine-tunes' curves (validation: the fixed batch of training-demo arms; step 0 is the starting "
           "policy; training loss: the mean of the first and of the last 20 steps):", "",
           "| fine-tune | seed | steps | validation at step 0 | kept step | kept validation | change | "
           "training loss first → last |", "|---|---|---|---|---|---|---|---|"]
    for label, c in curves.items():
        seeds = [r["seed"] for r in study.get("runs", []) if r["label"] == label]  # the program's seed order
        for r in curve_summary(c):
            seed = seeds[r["seed_index"]] if r["seed_index"] < len(seeds) else f"column {r['seed_index']}"
            out.append(f"| {label} | {seed} | {r['steps']} | {r['val0']:.4f} | {r['kept_step']} | {r['kept_val']:.4f} | "
                       f"{r['change']:+.1%} | {r['first']:.4f} → {r['last']:.4f} |")
    return out + [""]


def label_summary(s: ArmScores) -> dict:
    """One label's pooled numbers at one sigma (``None`` where no arm qualifies)."""
    f = s.frechet[s.on_board]
    drawn = s.jerk[np.isfinite(s.jerk)]
    return dict(frechet_on_board=float(f.mean()) if f.size else None,
                off_board_rate=float((~s.on_board).mean()) if s.on_board.size else None,
                median_jerk=float(np.median(drawn)) if drawn.size else None, arms=int(s.on_board.size))


def _fmt(v, stat: str) -> str:
    if v is None:
        return "n/a"
    return f"{v:.3f}" if stat == "off_board_rate" else f"{v:.2f}" if stat == "frechet_on_board" else f"{v:.4g}"


def _diff(r: dict, stat: str) -> str:
    d = r[stat]
    if d["diff"] is None:
        return "n/a"
    ci = "" if d["ci"] is None else f" [{_fmt(d['ci'][0], stat)}, {_fmt(d['ci'][1], stat)}]"
    return _fmt(d["diff"], stat) + ci


def _comparisons(study: dict, resamples: int, seed: int) -> dict:
    """``{(sigma, base): bootstrap result or None}`` of ``end_to_end - base``."""
    out = {}
    for sigma in study["sigmas"]:
        for base in COMPARISONS:
            seeds, b, o = paired_scores(study, base, "end_to_end", sigma)
            out[sigma, base] = seed_bootstrap(b, o, resamples, seed) if seeds else None
    return out


def _clean_frechet(study: dict, label: str) -> float | None:
    seeds, scores = arm_scores(study, label, 0.0)
    return label_summary(scores)["frechet_on_board"] if seeds else None


def bar_checks(study: dict, comparisons: dict) -> list[tuple[bool | None, str]]:
    """The bar's conditions: ``(met, line)``; ``met`` is ``None`` where the study lacks what it needs."""
    lines = []
    for sigma, base in _BAR_BELOW:
        r = comparisons.get((sigma, base))
        for stat in ("frechet_on_board", "off_board_rate"):
            what = f"σ={sigma:g}: end_to_end below {base} on {_NAMES[stat]}"
            if r is None or r[stat]["ci"] is None:
                lines.append((None, f"{what}: not evaluated"))
                continue
            lines.append((r[stat]["ci"][1] < 0, f"{what}: Δ {_diff(r, stat)} ({r['seeds']} seeds)"))
    e2e, kin = (_clean_frechet(study, label) for label in ("end_to_end", "kinematic"))
    what = "σ=0: end_to_end's clean on-board Fréchet no more than 10% above kinematic's"
    if 0.0 not in study["sigmas"] or e2e is None or kin is None:
        lines.append((None, f"{what}: not evaluated"))
    else:
        lines.append((e2e <= 1.1 * kin, f"{what}: {e2e:.2f} vs {kin:.2f} ({e2e / kin - 1:+.1%})"))
    return lines


def format_report(study: dict, resamples: int = 10000, seed: int = 0, curves: dict | None = None) -> str:
    """The Markdown section of the study (see the module docstring); ``curves``: :func:`read_curves`."""
    comps = _comparisons(study, resamples, seed)
    seeds = sorted({r["seed"] for r in study["records"]})
    out = [BEGIN, "## The arm study: every label on the held-out demo", "",
           f"{study['shape']}, demo {study['fold']} held out (every policy trained, and selected, on the other six); "
           f"seeds {', '.join(map(str, seeds))}; {study['arms']} arms per (label, seed, sigma) "
           f"({study['repeats']} noise draws of the held-out demo, {study['points']} pen points), the same noise keys "
           "under every label. Data: `study.json` (one record per label, seed and sigma; the paired differences "
           "recompute from it).", ""]
    if study["controls"]:
        out += ["noise_control's feedback noise, measured on the arm (`studies.arm.noise_match`): RMS pen error "
                "at the feedback points, LASA units, and the input noise it gave (model units):", "",
                "| seed | sigma | RMS error at sigma | at 0 | induced | input_noise (base) | LASA steps (of which sim) |",
                "|---|---|---|---|---|---|---|"]
        for c in sorted(study["controls"], key=lambda c: c["seed"]):
            out.append(f"| {c['seed']} | {c.get('sigma', float('nan')):g} | {c.get('rms_noisy', float('nan')):.3f} | "
                       f"{c.get('rms_clean', float('nan')):.3f} | {c.get('rms_induced', float('nan')):.3f} | "
                       f"{c.get('input_noise', float('nan')):.4f} ({c.get('base_input_noise', float('nan')):g}) | "
                       f"{c.get('steps', '?')} ({c.get('sim_steps', '?')}) |")
        out.append("")
    out += _curve_lines(curves or {}, study)
    out += ["Per label, pooled over seeds (on-board Fréchet: the arms that never left the board; off-board rate: "
            "left the board or diverged; median jerk: mean squared jerk of the arms that drew):", "",
            "| sigma | label | seeds | arms | on-board Fréchet | off-board rate | median jerk |", "|---|---|---|---|---|---|---|"]
    for sigma in study["sigmas"]:
        for label in LABELS:
            sd, sc = arm_scores(study, label, sigma)
            if sd:
                m = label_summary(sc)
                out.append(f"| {sigma:g} | {label} | {len(sd)} | {m['arms']} | " +
                           " | ".join(_fmt(m[k], k) for k in STATS) + " |")
    out += ["", f"Paired differences end_to_end − X (negative: end to end better), seed-level bootstrap "
            f"{100 * 0.95:.0f}% CIs ({resamples} draws: seeds, then arms within each drawn seed):", "",
            "| sigma | X | seeds | Δ on-board Fréchet | Δ off-board rate | Δ median jerk |", "|---|---|---|---|---|---|"]
    for (sigma, base), r in comps.items():
        if r is not None:
            out.append(f"| {sigma:g} | {base} | {r['seeds']} | " + " | ".join(_diff(r, k) for k in STATS) + " |")
    checks = bar_checks(study, comps)
    met = all(m is True for m, _ in checks)
    out += ["", f"**The study's bar: {'met' if met else 'not met'}** "
            f"({sum(m is True for m, _ in checks)} of {len(checks)} conditions):", ""]
    out += [f"- {'met' if m else 'not evaluated' if m is None else 'NOT met'}: {line}" for m, line in checks]
    return "\n".join(out + ["", END]) + "\n"


def write_report(path: str | os.PathLike, section: str) -> None:
    """Writes ``section`` into ``path`` atomically: over its old section, else after its title line, else alone."""
    p = pathlib.Path(path)
    old = p.read_text() if p.is_file() else ""
    if BEGIN in old and END in old.split(BEGIN, 1)[1]:
        head, rest = old.split(BEGIN, 1)
        text = head + section.rstrip("\n") + rest.split(END, 1)[1]
    elif old.startswith("# "):
        title, _, body = old.partition("\n")
        text = f"{title}\n\n{section}\n{body.lstrip(chr(10))}"
    else:
        text = section + ("\n" + old if old else "")
    write_text(p, text)
