"""The multi-task ESL's training loss over the first BPTT updates from its warm start, per optimiser.

    python -m eval.step_probe --run DIR [--opt adam:1e-4 sgd:1e-2 ...] [--at 1 2 3 5 10 20 40] [--draws 4] --json FILE
    python -m eval.step_probe --show FILE...          # the table of such files

``DIR``: a finished (or at least reservoir- and λ-chosen) ``train.lasa_multi`` ESL run (its
``config.json`` and ``choices.json``). Writes ``FILE`` (:func:`esl_mjx.multitask.step_probe.probe_steps`,
with the run folder's name) and prints the table (:func:`esl_mjx.report.step_probe.step_table`).
"""

from __future__ import annotations

import argparse
import pathlib

from esl_mjx.errors import InvalidConfigError
from esl_mjx.multitask.pipeline import read_chosen_esl
from esl_mjx.multitask.step_probe import parse_spec, probe_steps
from esl_mjx.report.step_probe import step_table
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.step_probe", description=__doc__.splitlines()[0])
    p.add_argument("--run", help="a multi-task ESL run folder with config.json and choices.json")
    p.add_argument("--show", nargs="+", help="print the table of these --json files instead")
    p.add_argument("--opt", nargs="+", default=["adam:1e-4", "adam:1e-5", "sgd:1e-2", "sgd:1e-1"])
    p.add_argument("--at", type=int, nargs="+", default=[1, 2, 3, 5, 10, 20, 40])
    p.add_argument("--draws", type=int, default=4)
    p.add_argument("--json")
    a = p.parse_args(argv)
    if a.show:
        print(step_table([read_json(f) for f in a.show]))
        return
    if not a.run or not a.json:
        raise InvalidConfigError(f"--run {a.run!r} --json {a.json!r}: both are needed (or --show FILE...)")
    specs = [parse_spec(s) for s in a.opt]
    cfg, rec = read_chosen_esl(a.run)
    out = probe_steps(cfg, rec["ridge"], specs, tuple(a.at), a.draws)
    out.update(run=pathlib.Path(a.run).name, fold=cfg.run.fold, ridge=rec["ridge"], shapes=list(cfg.shapes))
    write_json(a.json, out)
    print(step_table([out]))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
