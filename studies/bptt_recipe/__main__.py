"""The BPTT-recipe study's command lines:

    python -m studies.bptt_recipe step-probe --run DIR [--opt adam:1e-4 sgd:1e-2 ...] [--at 1 2 3 5 10 20 40]
        [--draws 4] --json FILE
    python -m studies.bptt_recipe score-sensitivity --run DIR [--eps 1e-5 1e-4 1e-3] [--draws 8] --json FILE
    python -m studies.bptt_recipe {step-probe,score-sensitivity} --show FILE...   # the table of such files
    python -m studies.bptt_recipe compare --default FILE... --variant FILE... [--model esl]

``step-probe`` (:func:`studies.bptt_recipe.step_probe.probe_steps`) and ``score-sensitivity``
(:func:`studies.bptt_recipe.score_sensitivity.score_sensitivity`) measure the chosen ESL of ``DIR``, a
``train.lasa_multi`` run with its ``config.json`` and ``choices.json``, write ``FILE`` (with the run
folder's name) and print its table (:mod:`studies.bptt_recipe.report`). ``compare``: a recipe variant
against the default on the same held-out folds, from ``eval.table_multi --gather`` records (``FILE:esl``
keeps only that model's runs): one row per fold both hold, and the mean.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import run_cli
from studies import dispatch

__all__ = ["main", "step_probe_main", "score_sensitivity_main", "compare_main"]


def _parser(command: str, description: str, run_help: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m studies.bptt_recipe {command}", description=description)
    p.add_argument("--run", help=run_help)
    p.add_argument("--show", nargs="+", help="print the table of these --json files instead")
    p.add_argument("--json")
    return p


def _record(a, table, prepare) -> None:
    """``--show``: the table of the files; else ``prepare()`` checks the flags and gives the probe, which
    measures the run's chosen ESL at its λ; the record is written and its table printed."""
    from esl_mjx.multitask.pipeline import read_chosen_esl
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.run.run_dir import read_json

    if a.show:
        print(table([read_json(f) for f in a.show]))
        return
    if not a.run or not a.json:
        raise InvalidConfigError(f"--run {a.run!r} --json {a.json!r}: both are needed (or --show FILE...)")
    probe = prepare()
    cfg, rec = read_chosen_esl(a.run)
    out = probe(cfg, rec["ridge"])
    out.update(run=pathlib.Path(a.run).name, fold=cfg.run.fold, ridge=rec["ridge"], shapes=list(cfg.shapes))
    write_json(a.json, out)
    print(table([out]))


def _step_probe(argv: list[str] | None) -> None:
    from studies.bptt_recipe.report import step_table
    from studies.bptt_recipe.step_probe import parse_spec, probe_steps

    p = _parser("step-probe", "The multi-task ESL's training loss over the first BPTT updates from its warm "
                "start, per optimiser.", "a multi-task ESL run folder with config.json and choices.json")
    p.add_argument("--opt", nargs="+", default=["adam:1e-4", "adam:1e-5", "sgd:1e-2", "sgd:1e-1"])
    p.add_argument("--at", type=int, nargs="+", default=[1, 2, 3, 5, 10, 20, 40])
    p.add_argument("--draws", type=int, default=4)
    a = p.parse_args(argv)

    def prepare():
        specs = [parse_spec(s) for s in a.opt]
        return lambda cfg, lam: probe_steps(cfg, lam, specs, tuple(a.at), a.draws)

    _record(a, step_table, prepare)


def _score_sensitivity(argv: list[str] | None) -> None:
    from studies.bptt_recipe.report import sensitivity_table
    from studies.bptt_recipe.score_sensitivity import score_sensitivity

    p = _parser("score-sensitivity", "The validation Fréchet a multi-task BPTT recipe is chosen on, under tiny "
                "random parameter moves.", "a finished multi-task ESL run folder")
    p.add_argument("--eps", type=float, nargs="+", default=[1e-5, 1e-4, 1e-3])
    p.add_argument("--draws", type=int, default=8)
    a = p.parse_args(argv)

    def prepare():
        if a.draws < 1 or any(not e > 0 for e in a.eps):
            raise InvalidConfigError(f"--draws {a.draws} / --eps {a.eps}: need draws >= 1 and every eps > 0")
        return lambda cfg, lam: score_sensitivity(cfg, lam, tuple(a.eps), a.draws)

    _record(a, sensitivity_table, prepare)


def _compare(argv: list[str] | None) -> None:
    from esl_mjx.report.multitask_protocols import read_gathered
    from studies.bptt_recipe.recipe_comparison import comparison_text

    p = argparse.ArgumentParser(prog="python -m studies.bptt_recipe compare",
                                description="A multi-task ESL recipe variant against the default on the same held-out folds.")
    p.add_argument("--default", nargs="+", required=True, help="gathered records of the default recipe")
    p.add_argument("--variant", nargs="+", required=True, help="gathered records of the variant")
    p.add_argument("--model", default="esl")
    a = p.parse_args(argv)
    print(comparison_text(read_gathered(a.default), read_gathered(a.variant), a.model))


def step_probe_main(argv: list[str] | None = None) -> int:
    return run_cli(_step_probe, argv)


def score_sensitivity_main(argv: list[str] | None = None) -> int:
    return run_cli(_score_sensitivity, argv)


def compare_main(argv: list[str] | None = None) -> int:
    return run_cli(_compare, argv)


def main(argv: list[str] | None = None) -> int:
    commands = {"step-probe": step_probe_main, "score-sensitivity": score_sensitivity_main, "compare": compare_main}
    return dispatch("python -m studies.bptt_recipe", commands, argv)


if __name__ == "__main__":
    sys.exit(main())
