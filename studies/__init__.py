"""Studies: one folder per research question, each with its command line, config, report and GPU script.

A study may use the library (``esl_mjx``, ``robots``, ``tasks``) and the configs as code
(``train.configs``), never another study; nothing outside ``studies`` imports one
(``tests/test_layering.py``). Each runs as ``python -m studies <name> ...`` or ``python -m studies.<name> ...``:

* ``arm``: on the simulated Panda under joint noise, the end-to-end ESL against the kinematic one,
  a kinematic ESL trained with matched feedback noise, and the FF baselines, every policy on one
  held-out demo with the same noise keys (``train``, ``evaluate``, ``merge``, ``report``, and ``program``: all of
  it in one process, every seed's end-to-end fine-tune one compiled program; ``gpu.sh``);
* ``bptt_recipe``: why BPTT does not move the multi-task ESL's ridge warm start: its first updates
  (``step-probe``), the validation score under tiny random moves (``score-sensitivity``), a recipe
  variant against the default fold by fold (``compare``);
* ``heldout_floor``: what the demos alone allow on a held-out demo (two-demo mixtures, nearest and
  mean demo, start-conditioned predictors), the floor file the held-out tables read;
* ``recovery``: a ridge ESL that comes back after a push and generalises, every choice by inner folds:
  corrective pushed copies and DART-style noisy copies of the demos (``run``, ``runs``, ``rescore``,
  ``report``; ``gpu.sh``; docs/recovery.md).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable

__all__ = ["STUDIES", "dispatch"]

STUDIES = ("arm", "bptt_recipe", "heldout_floor", "recovery")


def dispatch(prog: str, commands: dict[str, str | Callable[[list[str]], int]], argv: list[str] | None) -> int:
    """Runs subcommand ``argv[0]`` of ``commands`` (name -> its ``main``, or ``"module:function"``, imported
    only when chosen) on ``argv[1:]``; none or an unknown one: one line on stderr, status 2.

    >>> dispatch("prog", {"a": "builtins:len"}, ["b"])
    2
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] in (["-h"], ["--help"]):
        print(f"usage: {prog} {{{','.join(commands)}}} ...")
        return 0
    if not argv or argv[0] not in commands:
        got = f"unknown command {argv[0]!r}" if argv else "no command given"
        print(f"error: {got}: {prog} takes one of {', '.join(commands)}", file=sys.stderr)
        return 2
    run = commands[argv[0]]
    if isinstance(run, str):
        module, function = run.split(":")
        run = getattr(importlib.import_module(module), function)
    return run(argv[1:])
