"""The evaluation commands as one: ``esl-eval SUB ...`` is ``python -m eval SUB ...`` is ``python -m eval.<SUB> ...``.

    esl-eval --help                   # the subcommands, each with its module's first docstring line
    esl-eval sim-tables FILE... --base A --other B

``SUB`` is the module's name with ``-`` for ``_`` (``sim-tables``: :mod:`eval.sim_tables`); its flags and
output are the module's own (``esl-eval SUB --help``). ``eval.render`` and ``eval.export`` are commands
of their own (``esl-render``, ``esl-export``). An unknown subcommand is one line on stderr, exit status 2.
"""

from __future__ import annotations

import ast
import importlib
import pathlib
import sys

__all__ = ["SUBCOMMANDS", "summary", "usage", "main"]

SUBCOMMANDS = ("dataset", "export-check", "nested-grid", "paired", "policy", "protocols", "sim", "sim-replay",
               "sim-tables", "table", "table-multi", "templates", "worst-folds")


def summary(sub: str) -> str:
    """The first line of ``eval.<sub>``'s docstring, read from its file: ``--help`` starts no JAX."""
    path = pathlib.Path(__file__).with_name(f"{sub.replace('-', '_')}.py")
    return (ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or "").splitlines()[0]


def usage() -> str:
    """``esl-eval --help``: how to call it, then one line per subcommand."""
    width = max(map(len, SUBCOMMANDS))
    rows = "\n".join(f"  {sub:<{width}}  {summary(sub)}" for sub in SUBCOMMANDS)
    return ("usage: esl-eval SUBCOMMAND [ARGS...]   (or: python -m eval SUBCOMMAND [ARGS...])\n\n"
            f"subcommands (esl-eval SUBCOMMAND --help for its flags):\n{rows}")


def main(argv: list[str] | None = None) -> int:
    """Runs ``eval.<SUB>.main(ARGS)`` of ``argv = [SUB, *ARGS]``; its exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    sub, rest = argv[0], argv[1:]
    if sub not in SUBCOMMANDS:
        print(f"error: esl-eval has no subcommand {sub!r}; valid: {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return 2
    return importlib.import_module(f"eval.{sub.replace('-', '_')}").main(rest)


if __name__ == "__main__":
    sys.exit(main())
