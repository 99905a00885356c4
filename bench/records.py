"""What a benchmark keeps and prints: its records, written as they are measured and read back, and their
Markdown tables.

A run may be cut by a time limit or fail at one size (out of memory at the largest batch): each record
goes to disk as soon as it is measured, and a failed measurement is reported and kept with its error
while the others still run. ``--show`` prints from the kept file the table the run printed at its end.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys
import traceback
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["append_jsonl", "read_jsonl", "read_rows", "print_kept", "attempt", "cell", "row", "header", "table",
           "markdown_tables"]


def append_jsonl(path: str | os.PathLike, record: dict) -> None:
    """Appends ``record`` to ``path`` as one JSON line, flushed and synced: a time limit keeps the finished ones."""
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def read_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of an :func:`append_jsonl` file, one a non-empty line."""
    lines = pathlib.Path(path).read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def read_rows(paths: Iterable[str | os.PathLike], what: str) -> list[dict]:
    """The ``"rows"`` of every JSON record in ``paths``, in order; a :class:`~esl_mjx.errors.RunFileError`
    naming the file (``what``: the command that writes them) for one that is missing, damaged or has none."""
    from esl_mjx.errors import RunFileError
    from esl_mjx.run.run_dir import read_json

    files = [(path, read_json(path)) for path in paths]
    bad = [path for path, f in files if not isinstance(f.get("rows"), list)]
    if bad:
        raise RunFileError(f"{bad[0]} is not a {what} --json file (no 'rows' list)")
    return [r for _, f in files for r in f["rows"]]


def print_kept(path: str | None, show: Callable[[str], str]) -> bool:
    """``--show F``: prints ``show(F)`` (the tables of a kept record) and returns True; False without ``F``;
    a missing ``F`` is an :class:`~esl_mjx.errors.InvalidConfigError` naming it (exit 2)."""
    from esl_mjx.errors import InvalidConfigError

    if path is None:
        return False
    if not os.path.isfile(path):
        raise InvalidConfigError(f"--show {path!r}: no such file")
    print(show(path))
    return True


def attempt(measure: Callable[[], Any], label: str) -> tuple[Any, Exception | None]:
    """``(measure(), None)``; if it raises, ``(None, the exception)`` after ``failed: label`` and the
    traceback on stderr, so that the caller keeps the failure in its record and measures on."""
    try:
        return measure(), None
    except Exception as e:  # e.g. RESOURCE_EXHAUSTED at a large batch
        print(f"failed: {label}", file=sys.stderr, flush=True)
        traceback.print_exc()
        return None, e


def cell(v: Any, spec: str, missing: str = "–") -> str:
    """A table cell: ``v`` formatted by ``spec``; ``missing`` for None, "–" for NaN, a string as it is.

    >>> cell(1234.5, ",.0f"), cell(None, ".1f", "n/a"), cell(float("nan"), ".1f"), cell("failed: OOM", ".2f")
    ('1,234', 'n/a', '–', 'failed: OOM')
    """
    if v is None:
        return missing
    if isinstance(v, str):
        return v
    return "–" if isinstance(v, float) and v != v else format(v, spec)


def row(cells: Iterable) -> str:
    """One line of a Markdown table: ``| a | b |``."""
    return "| " + " | ".join(map(str, cells)) + " |"


def header(cells: Iterable) -> str:
    """A Markdown table's header line and its ``|---|`` separator line."""
    cells = list(cells)
    return row(cells) + "\n|" + "---|" * len(cells)


def table(head: Iterable, rows: Iterable[Iterable]) -> str:
    """A Markdown table: :func:`header` of ``head``, then one :func:`row` a row."""
    return "\n".join([header(head), *map(row, rows)])


def markdown_tables(text: str) -> list[dict]:
    r"""The Markdown tables in ``text``: runs of ``|``-lines with a ``|---`` separator second.

    >>> markdown_tables("x\n| a | b |\n|---|---|\n| 1 | 2 |\ny")
    [{'header': ['a', 'b'], 'rows': [['1', '2']]}]
    """
    tables, block = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        if len(block) >= 2 and set("".join(block[1])) <= set("-: "):
            tables.append({"header": block[0], "rows": block[2:]})
        block = []
    return tables
