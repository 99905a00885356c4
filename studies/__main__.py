"""``python -m studies <study> ...`` is ``python -m studies.<study> ...`` (``-h``: the studies)."""

from __future__ import annotations

import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from studies import STUDIES, dispatch

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    return dispatch("python -m studies", {name: f"studies.{name}.__main__:main" for name in STUDIES}, argv)


if __name__ == "__main__":
    sys.exit(main())
