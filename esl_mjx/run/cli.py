"""What every command-line entry point shares: one-line user errors, validated folders.

A user error (any :class:`~esl_mjx.errors.EslMjxError`) prints one line naming the bad
value to stderr and exits with status 2, no traceback; bugs still raise.
"""

from __future__ import annotations

import math
import os
import pathlib
import sys
from collections.abc import Callable

from esl_mjx.errors import EslMjxError, InvalidConfigError

__all__ = ["run_cli", "writable_dir", "parse_floats", "parse_ints"]


def run_cli(fn: Callable[[list[str] | None], None], argv: list[str] | None = None) -> int:
    """Runs ``fn(argv)``; a user error becomes one stderr line and exit status 2."""
    try:
        fn(argv)
    except EslMjxError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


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
