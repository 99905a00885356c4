"""Configs as code: one module per model with ``default_config(shape, seed)``, each derived from
:func:`base_config` part by part (``dataclasses.replace`` of its reservoir, optimiser, readout, ...).

Each value keeps one line of *why*; the measurements behind them are in docs/results/esl_recipe.md,
"Why each value of `train/configs/`". The values are kept as dicts of one part's fields
(``TRAINING_DATA``: :class:`~esl_mjx.learn.config.DataConfig`, ``RESERVOIR``:
:class:`~esl_mjx.learn.config.ReservoirConfig`, ``SCHEDULE``: :class:`~esl_mjx.learn.config.OptimiserConfig`).
"""

from __future__ import annotations

import dataclasses
import importlib

from esl_mjx.learn.config import MODELS, RunConfig

__all__ = ["get_config", "base_config", "TRAINING_DATA", "RESERVOIR", "ESN_RIDGE", "SCHEDULE"]

# Every model's windows match the closed loop (stride 48, 21 windows, goal held) and carry input
# noise on all but the exact start point: the largest single gain measured (docs/results/esl_recipe.md).
TRAINING_DATA = dict(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1)

# The ESN's reservoir: the best point of the grid search on S (`python -m train.grid --shape S`).
RESERVOIR = dict(spectral_radius=0.5, leak=0.75, input_scale=2.0)
ESN_RIDGE = 1e-8

# The paper's schedule shape (10 warmup steps 1e-7 -> 1e-3, cosine to 1e-5) over 1000 decay steps, not 2000,
# for CPU time; a deviation from the paper (docs/results/single_task.md, "Protocol").
SCHEDULE = dict(steps=1010, warmup_steps=10, decay_steps=1000)


def base_config(model: str, shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """What every model's default starts from: the paper's values (App. C, ``RunConfig``'s defaults)
    with the training data of :data:`TRAINING_DATA`."""
    run = RunConfig(model=model, shape=shape, seed=seed)
    return dataclasses.replace(run, data=dataclasses.replace(run.data, **TRAINING_DATA))


def get_config(model: str, shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """``train/configs/<model>.py::default_config(shape, seed)``."""
    if model not in MODELS:
        from esl_mjx.errors import InvalidConfigError
        raise InvalidConfigError(f"unknown model {model!r}; valid: {', '.join(MODELS)}")
    return importlib.import_module(f"train.configs.{model}").default_config(shape, seed)
