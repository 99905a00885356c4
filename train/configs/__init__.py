"""Configs as code: one module per model with ``default_config(shape, seed)``."""

from __future__ import annotations

import importlib

from esl_mjx.learn.config import MODELS, RunConfig

__all__ = ["get_config", "TRAINING_DATA"]

# The training data of every model (tricks beyond the paper, measured in docs/results.md):
# windows of stride 48 (a window's last target is the next window's input, as in the closed
# loop), 21 of them (the closed loop's queries; the demo's final point held at the end), and
# Gaussian input noise (std 0.02 model units) on every window input but the first (the exact
# start point, which the closed loop also gets exactly).
TRAINING_DATA = dict(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1)

# Reservoir of both reservoir models (ESL, ESN), one setting for every shape: the best point of
# `python -m train.grid --shape S` (seed 0; runs/grid/esn_S.json; docs/results.md): ESN closed-loop
# Fréchet 0.142 on S at S = 0.5, alpha = 0.75, input scale 2.0, ridge 1e-8.
RESERVOIR = dict(spectral_radius=0.5, leak=0.75, input_scale=2.0)
ESN_RIDGE = 1e-8

# Gradient schedule: the paper's shape (10 warmup steps 1e-7 -> 1e-3, cosine to 1e-5) over 1000
# decay steps instead of 2000, to fit 36 runs into this session's CPU time (docs/results.md).
SCHEDULE = dict(steps=1010, warmup_steps=10, decay_steps=1000)


def get_config(model: str, shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """``train/configs/<model>.py::default_config(shape, seed)``."""
    if model not in MODELS:
        from esl_mjx.errors import InvalidConfigError
        raise InvalidConfigError(f"unknown model {model!r}; valid: {', '.join(MODELS)}")
    return importlib.import_module(f"train.configs.{model}").default_config(shape, seed)
