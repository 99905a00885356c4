"""esl_mjx: the Echo State Layer and a simulated Panda that learns to write."""

from esl_mjx import _xla_flags  # noqa: F401  (must run before JAX picks its CPU backend)
from esl_mjx.errors import (
    DataPackageMissingError,
    EslMjxError,
    InvalidConfigError,
    InvalidCurveError,
    UnknownShapeError,
)

__all__ = [
    "DataPackageMissingError",
    "EslMjxError",
    "InvalidConfigError",
    "InvalidCurveError",
    "UnknownShapeError",
]
