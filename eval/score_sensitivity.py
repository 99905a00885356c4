"""The validation Fréchet a multi-task BPTT recipe is chosen on, under tiny random parameter moves.

    python -m eval.score_sensitivity --run DIR [--eps 1e-5 1e-4 1e-3] [--draws 8] --json FILE
    python -m eval.score_sensitivity --show FILE...          # the table of such files

``DIR``: a finished ``train.lasa_multi`` ESL run (its ``config.json`` and ``choices.json``: the same
reservoir and λ). Writes ``FILE`` (:func:`esl_mjx.multitask.score_sensitivity.score_sensitivity`,
with the run folder's name) and prints the relative changes per ε.
"""

from __future__ import annotations

import argparse
import pathlib

from esl_mjx.errors import InvalidConfigError
from esl_mjx.multitask.pipeline import read_chosen_esl
from esl_mjx.multitask.score_sensitivity import score_sensitivity
from esl_mjx.report.score_sensitivity import sensitivity_table
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.score_sensitivity", description=__doc__.splitlines()[0])
    p.add_argument("--run", help="a finished multi-task ESL run folder")
    p.add_argument("--show", nargs="+", help="print the table of these --json files instead")
    p.add_argument("--eps", type=float, nargs="+", default=[1e-5, 1e-4, 1e-3])
    p.add_argument("--draws", type=int, default=8)
    p.add_argument("--json")
    a = p.parse_args(argv)
    if a.show:
        print(sensitivity_table([read_json(f) for f in a.show]))
        return
    if not a.run or not a.json:
        raise InvalidConfigError(f"--run {a.run!r} --json {a.json!r}: both are needed (or --show FILE...)")
    if a.draws < 1 or any(not e > 0 for e in a.eps):
        raise InvalidConfigError(f"--draws {a.draws} / --eps {a.eps}: need draws >= 1 and every eps > 0")
    cfg, rec = read_chosen_esl(a.run)
    out = score_sensitivity(cfg, rec["ridge"], tuple(a.eps), a.draws)
    out.update(run=pathlib.Path(a.run).name, fold=cfg.run.fold, ridge=rec["ridge"], shapes=list(cfg.shapes))
    write_json(a.json, out)
    print(sensitivity_table([out]))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
