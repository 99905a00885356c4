"""What every command-line entry point shares: its parser, one-line user errors, validated folders.

A user error (any :class:`~esl_mjx.errors.EslMjxError`) prints one line naming the bad
value to stderr and exits with status 2, no traceback; bugs still raise. A command is
``main(argv=None) -> int``, that is ``run_cli(_main, argv)`` of a ``_main`` that raises;
its parser is :func:`parser`, with the flags many commands share added by the ``add_*`` helpers.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
from collections.abc import Callable
from typing import Any

from esl_mjx.errors import EslMjxError, InvalidConfigError

__all__ = ["run_cli", "parser", "add_progress", "add_compilation_cache", "use_compilation_cache", "add_model_xml",
           "add_output_args", "emit", "writable_dir", "parse_floats", "parse_ints", "parse_onoff"]


def run_cli(fn: Callable[[list[str] | None], int | None], argv: list[str] | None = None) -> int:
    """Runs ``fn(argv)``: its exit status (0 when it returns None); a user error is one stderr line and 2.

    >>> run_cli(lambda argv: None), run_cli(lambda argv: 1)
    (0, 1)
    >>> def bad(argv):
    ...     raise InvalidConfigError("--steps -1 must be >= 0")
    >>> run_cli(bad)  # prints "error: --steps -1 must be >= 0" to stderr
    2
    """
    try:
        rc = fn(argv)
    except EslMjxError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return rc if isinstance(rc, int) else 0


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)


def parser(module: str, doc: str | None = None, *, one_line_errors: bool = False) -> argparse.ArgumentParser:
    """The parser of ``python -m module``, described by the first line of ``doc`` (the module's docstring).

    ``one_line_errors``: a flag argparse refuses is one ``error: ...`` line too, without the usage lines.

    >>> p = parser("eval.table", "Table 1 of the paper.\\n\\n    python -m eval.table --runs DIR")
    >>> p.prog, p.description
    ('python -m eval.table', 'Table 1 of the paper.')
    >>> parser("bench.latency").description is None
    True
    """
    cls = _OneLineParser if one_line_errors else argparse.ArgumentParser
    return cls(prog=f"python -m {module}", description=doc.splitlines()[0] if doc else None)


def add_progress(p: argparse.ArgumentParser) -> None:
    """``--no-progress``: no progress bar (``args.no_progress``)."""
    p.add_argument("--no-progress", action="store_true")


def add_compilation_cache(p: argparse.ArgumentParser) -> None:
    """``--compilation-cache DIR``: JAX's persistent compilation cache (:func:`use_compilation_cache`)."""
    p.add_argument("--compilation-cache", default=None, help="persistent XLA cache directory")


def use_compilation_cache(path: str | None, *, min_compile_secs: float | None = None) -> None:
    """Points JAX's persistent compilation cache at ``path`` (nothing when None): a rerun loads its compiles.

    ``min_compile_secs``: also cache programs that compile faster than JAX's default threshold.
    """
    if not path:
        return
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    if min_compile_secs is not None:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_secs)


def add_model_xml(p: argparse.ArgumentParser) -> None:
    """``--model-xml PATH`` (default ``$ESL_MJX_WRITER_XML``): a stripped standalone writer XML
    (``robots.write_stripped_xml``), for machines without Menagerie (``args.model_xml``)."""
    p.add_argument("--model-xml", default=os.environ.get("ESL_MJX_WRITER_XML"), help="standalone writer XML")


def add_output_args(p: argparse.ArgumentParser, run_help: str) -> None:
    """``--run DIR`` (what to measure), ``--show FILE...`` (print the table of earlier records instead) and
    ``--json FILE`` (where the record goes): a measurement's three flags; :func:`emit` writes and prints.

    >>> p = parser("eval.probe")
    >>> add_output_args(p, "a finished run folder")
    >>> a = p.parse_args(["--show", "a.json", "b.json"])
    >>> a.run, a.show, a.json
    (None, ['a.json', 'b.json'], None)
    """
    p.add_argument("--run", help=run_help)
    p.add_argument("--show", nargs="+", help="print the table of these --json files instead")
    p.add_argument("--json")


def emit(record: Any, path: str | os.PathLike | None, table: Callable[[Any], str]) -> None:
    """Writes ``record`` to ``path`` as JSON (atomically; not without a ``path``), then prints ``table(record)``:
    the record is on disk before its table is shown, and ``--show`` prints the same table from the file.

    >>> import json, pathlib, tempfile
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "r.json"
    >>> emit({"rows": [1, 2]}, out, lambda r: f"{len(r['rows'])} rows")
    2 rows
    >>> json.loads(out.read_text())
    {'rows': [1, 2]}
    """
    if path:
        from esl_mjx.run.atomic_write import write_json

        write_json(path, record)
    print(table(record))


def writable_dir(path: str, flag: str) -> pathlib.Path:
    """Creates ``path`` if needed and checks it can be written, before any compute."""
    p = pathlib.Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InvalidConfigError(f"{flag} {path!r} cannot be created: {e.strerror}") from None
    if not p.is_dir() or not os.access(p, os.W_OK | os.X_OK):
        raise InvalidConfigError(f"{flag} {path!r} is not a writable folder")
    return p


def parse_floats(text: str, flag: str, *, nonnegative: bool = True) -> list[float]:
    """Parses ``"0,0.005,0.01"``; refuses NaN, inf and (by default) negative values."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InvalidConfigError(f"{flag} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise InvalidConfigError(f"{flag} is empty: {text!r}")
    for v in values:
        if not math.isfinite(v) or (nonnegative and v < 0):
            raise InvalidConfigError(f"{flag} value {v} must be finite{' and ≥ 0' if nonnegative else ''}")
    return values


def parse_ints(text: str, flag: str, *, lo: int | None = None, hi: int | None = None) -> list[int]:
    """Parses ``"0,3,6"``; refuses a non-integer, an empty list and values outside ``[lo, hi]``.

    >>> parse_ints("0, 3,6", "--folds", lo=0, hi=6)
    [0, 3, 6]
    >>> parse_ints("1,2.5", "--batches", lo=1)
    Traceback (most recent call last):
    ...
    esl_mjx.errors.InvalidConfigError: --batches must be comma-separated integers in [1, inf), got '1,2.5'
    """
    low, high = "(-inf" if lo is None else f"[{lo}", "inf)" if hi is None else f"{hi}]"
    bounds = "" if lo is None and hi is None else f" in {low}, {high}"
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = None
    if not values or any((lo is not None and v < lo) or (hi is not None and v > hi) for v in values):
        raise InvalidConfigError(f"{flag} must be comma-separated integers{bounds}, got {text!r}")
    return values


def parse_onoff(text: str, flag: str) -> list[bool]:
    """Parses ``"on,off"``: a comma-separated list of ``on`` / ``off``, refused if empty or anything else.

    >>> parse_onoff("on, off", "--remat")
    [True, False]
    """
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words or any(w not in ("on", "off") for w in words):
        raise InvalidConfigError(f"{flag} takes a comma-separated list of on/off, got {text!r}")
    return [w == "on" for w in words]
