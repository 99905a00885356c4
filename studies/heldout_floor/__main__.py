"""The held-out references of a shape's demos (no model): best two-demo mixture, nearest demo, mean demo.

    python -m studies.heldout_floor --shapes S,C,L --out docs/data/heldout_floor.json
    python -m studies.heldout_floor --read docs/data/heldout_floor.json [--against SUMMARY.json... --variant esl_cv]

Computes (or reads back) :mod:`studies.heldout_floor.references` per shape and prints a Markdown table:
the three references, then (in files that hold them) the three start-conditioned predictors, which
see only the held-out demo's start, and the one of them chosen by inner folds. ``--against`` adds a model's held-out Fréchet
(``train.sweep`` summaries), its ratio to the oracle, what a 20% improvement on it would score, and
on how many shapes each predictor is below it.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.data import lasa
from esl_mjx.report import heldout_floor
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]

START_PREDICTORS = dict(zip((*heldout_floor.START_PREDICTORS, heldout_floor.INNER_PRIOR),
                            ("start-matched pair (no model)", "mean moved to the start (no model)",
                             "nearest start, moved (no model)", "one of the three, chosen by inner folds (no model)")))


def _main(argv: list[str] | None) -> None:
    p = argparse.ArgumentParser(prog="python -m studies.heldout_floor", description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--shapes", help="comma-separated LASA shapes ('all': the 30) to compute")
    src.add_argument("--read", help="a JSON written by --out: print it")
    p.add_argument("--out", default=None, help="with --shapes: write the references here (JSON)")
    p.add_argument("--against", nargs="*", default=(), help="train.sweep summaries: compare a model's held-out score")
    p.add_argument("--variant", default="esl_cv", help="with --against: the model")
    a = p.parse_args(argv)
    if a.read:
        refs = read_json(a.read)
    else:
        shapes = lasa.resolve_shapes(a.shapes.strip())  # every name checked before compute
        from studies.heldout_floor.references import shape_references

        refs = {s: shape_references(lasa.load(s).pos) for s in shapes}
        if a.out:
            write_json(a.out, refs)
    model = {}
    if a.against:
        from esl_mjx.report.protocols import load_summaries, protocol_table

        model = {s: row["heldout"]["mean"] for (v, s), row in protocol_table(load_summaries(a.against)).items()
                 if v == a.variant and "heldout" in row}
    starts = [k for k in START_PREDICTORS if any(k in r for r in refs.values())]  # older files lack them
    head = "".join(f" {START_PREDICTORS[k]} |" for k in starts)
    extra = f" {a.variant} held out | ÷ oracle | 0.8 × {a.variant} |" if model else ""
    print("| shape | best two-demo mixture (oracle) | nearest other demo | mean of the other demos |" + head + extra)
    print("|---|---|---|---|" + "---|" * (len(starts) + (3 if model else 0)))
    for s, r in refs.items():
        o = r["pair_mix_oracle"]["mean"]
        pred = "".join(f" {r[k]['mean']:.2f} |" if k in r else " - |" for k in starts)
        cells = f" {model[s]:.2f} | {model[s] / o:.2f} | {0.8 * model[s]:.2f} |" if s in model else (" - | - | - |" if model else "")
        print(f"| {s} | {o:.2f} | {r['nearest_other']['mean']:.2f} | {r['mean_of_others']['mean']:.2f} |" + pred + cells)
    both = [s for s in refs if s in model]
    if both:
        below = [s for s in both if 0.8 * model[s] < refs[s]["pair_mix_oracle"]["mean"]]
        print(f"\n0.8 × {a.variant} below the oracle on {len(below)} of {len(both)} shapes: {', '.join(below) or 'none'}.")
        for k in starts:
            have = [s for s in both if k in refs[s]]
            wins = [s for s in have if refs[s][k]["mean"] < model[s]]
            print(f"{START_PREDICTORS[k]} below {a.variant} on {len(wins)} of {len(have)} shapes: {', '.join(wins) or 'none'}.")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
