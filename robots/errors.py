"""Errors of ``robots``: it imports nothing of esl_mjx, so it has its own (the library wraps them).

``RobotModelError`` is the base; each also derives from the builtin it refines, so callers that
catch ``FileNotFoundError`` keep working.
"""

from __future__ import annotations

__all__ = ["RobotModelError", "MenagerieModelMissingError"]


class RobotModelError(Exception):
    """Base class of every error raised on purpose by ``robots``."""


class MenagerieModelMissingError(RobotModelError, FileNotFoundError):
    """The Menagerie robot model cannot be found offline (``MENAGERIE_ROOT`` unset or wrong)."""
