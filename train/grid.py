"""Reservoir hyperparameter grid search (paper, Sec. 4.2.1 and App. C: "a grid search over candidate sets").

    python -m train.grid --shape S [--seed 0] [--out runs/grid/esn_S.json] [--small]
    python -m train.grid --nested --shape S [--folds 0,3,6] --out docs/grid/nested_S.json

Scores every (spectral radius, leak, input scale, ridge λ) of the grid by the closed-loop
Fréchet distance of the fitted ESN (:mod:`esl_mjx.learn.grid_search`); logs a line per
reservoir, prints the five best and writes every score to ``--out`` (JSON). ``--nested``: the
held-out protocol's version (:mod:`esl_mjx.learn.nested_grid`), each fold's values chosen by
leave-one-out inside its six training demos, with the training data of the table's models
(``train/configs``); ``--out`` is required and written after every fold; a rerun keeps the folds it holds.
"""

from __future__ import annotations

import json
import pathlib
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.data.lasa import resolve_name
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.grid_search import GRID, SMALL_GRID, grid_search_report
from esl_mjx.run.cli import parser, run_cli
from train.configs import get_config

__all__ = ["main"]


def _folds(text: str) -> tuple[int, ...]:
    from esl_mjx.learn.protocol import N_DEMOS

    try:
        folds = tuple(int(f) for f in text.split(","))
    except ValueError:
        raise InvalidConfigError(f"--folds {text!r}: comma-separated integers") from None
    if not folds or any(not 0 <= f < N_DEMOS for f in folds):
        raise InvalidConfigError(f"--folds {text!r}: each must be in [0, {N_DEMOS})")
    return folds


def _nested(shape: str, seed: int, folds: tuple[int, ...], out: str) -> None:
    import numpy as np

    from esl_mjx.learn.nested_grid import NESTED_GRID, nested_fold
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.run.run_dir import read_json
    from train.configs import TRAINING_DATA, base_config

    base = base_config("esn", shape, seed)
    head = {"shape": shape, "seed": seed, "grid": {a: list(v) for a, v in NESTED_GRID.items()},
            "training_data": TRAINING_DATA}
    done = []
    if pathlib.Path(out).is_file():  # a rerun keeps the folds already there (same search only)
        old = read_json(out)
        if {k: old.get(k) for k in head} != json.loads(json.dumps(head)):
            raise InvalidConfigError(f"--out {out!r} holds another search (shape, seed, grid or training data)")
        done = old["folds"]
    for k in folds:
        if any(f["fold"] == k for f in done):
            print(f"fold {k}: already in {out}", flush=True)
            continue
        done.append(nested_fold(base, k, NESTED_GRID))
        done.sort(key=lambda f: f["fold"])
        write_json(out, {**head, "folds": done, "heldout_mean": float(np.mean([f["chosen_heldout"] for f in done]))})
        print(f"fold {k}: chosen {done[-1]['chosen']}, inner {done[-1]['chosen_inner']:.3f}, "
              f"held out {done[-1]['chosen_heldout']:.3f}", flush=True)


def _main(argv: list[str] | None) -> None:
    p = parser("train.grid", __doc__)
    p.add_argument("--shape", default="Sshape")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--small", action="store_true", help="2 x 2 x 2 x 3 grid (tests)")
    p.add_argument("--nested", action="store_true", help="nested in leave-one-demo-out (held-out protocol)")
    p.add_argument("--folds", default="0,1,2,3,4,5,6", help="outer folds of --nested")
    args = p.parse_args(argv)
    shape = resolve_name(args.shape)
    if args.nested:
        if args.out is None or args.small:
            raise InvalidConfigError("--nested needs --out and takes no --small")
        from esl_mjx.run.cli import writable_dir

        writable_dir(str(pathlib.Path(args.out).parent), "--out")
        _nested(shape, args.seed, _folds(args.folds), args.out)
        return
    base = get_config("esn", shape, args.seed)
    rows = grid_search_report(base, SMALL_GRID if args.small else GRID, args.out)
    print("best:", json.dumps(rows[:5], indent=None))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
