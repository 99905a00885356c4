"""Configs as code: one module per model with ``default_config(shape, seed)``."""

from __future__ import annotations

import importlib

from esl_mjx.run_config import MODELS, RunConfig

__all__ = ["get_config"]


def get_config(model: str, shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """``train/configs/<model>.py::default_config(shape, seed)``."""
    if model not in MODELS:
        from esl_mjx.errors import InvalidConfigError
        raise InvalidConfigError(f"unknown model {model!r}; valid: {', '.join(MODELS)}")
    return importlib.import_module(f"train.configs.{model}").default_config(shape, seed)
