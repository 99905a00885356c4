"""Reservoir hyperparameter grid search (paper, Sec. 4.2.1 and App. C: "a grid search over candidate sets").

    python -m train.grid --shape S [--seed 0] [--out runs/grid/esn_S.json] [--small]

Scores every (spectral radius, leak, input scale, ridge λ) of the grid by the closed-loop
Fréchet distance of the fitted ESN (:mod:`esl_mjx.learn.grid_search`); logs a line per
reservoir, prints the five best and writes every score to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.data.lasa import resolve_name
from esl_mjx.learn.grid_search import GRID, SMALL_GRID, grid_search_report
from esl_mjx.run.cli import run_cli
from train.configs import get_config

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = argparse.ArgumentParser(prog="python -m train.grid", description=__doc__.splitlines()[0])
    p.add_argument("--shape", default="Sshape")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--small", action="store_true", help="2 x 2 x 2 x 3 grid (tests)")
    args = p.parse_args(argv)
    base = get_config("esn", resolve_name(args.shape), args.seed)
    rows = grid_search_report(base, SMALL_GRID if args.small else GRID, args.out)
    print("best:", json.dumps(rows[:5], indent=None))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
