"""esl_mjx: the Echo State Layer and a simulated Panda that learns to write.

The public names below are re-exported lazily (PEP 562): ``import esl_mjx`` stays cheap
(no MuJoCo, Flax or JAX import) and sets the XLA CPU flag before JAX starts; the first use
of a name imports its module. Every concept lives in the module named after it:

>>> import esl_mjx
>>> esl_mjx.frechet.__module__, esl_mjx.EchoStateLayer.__module__
('esl_mjx.data.metrics', 'esl_mjx.models.esl')
"""

from __future__ import annotations

import importlib

from esl_mjx import _xla_flags  # noqa: F401  (must run before JAX picks its CPU backend)
from esl_mjx.errors import *  # noqa: F403  (errors are light and always needed)
from esl_mjx.errors import __all__ as _error_names

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    # data
    "SHAPES": "data.lasa", "PAPER_SHAPES": "data.lasa", "LasaShape": "data.lasa", "load_shape": "data.lasa:load",
    "Windows": "data.windows", "Normaliser": "data.windows", "make_windows": "data.windows", "fit_normaliser": "data.windows",
    "normalise": "data.windows", "denormalise": "data.windows",
    # metrics
    "frechet": "data.metrics", "dtw": "data.metrics", "dtw_velocity": "data.metrics", "mean_squared_jerk": "data.metrics",
    # the layer and its reservoir
    "Reservoir": "models.reservoir", "build_reservoir": "models.reservoir", "estimate_spectral_radius": "models.reservoir",
    "EchoStateLayer": "models.esl", "Fixed": "models.esl", "contraction": "models.echo_state",
    # models under one interface
    "RunConfig": "learn.config", "ReservoirConfig": "learn.config", "OptimiserConfig": "learn.config",
    "BpttConfig": "learn.config", "DataConfig": "learn.config", "ReadoutConfig": "learn.config",
    "EvaluationConfig": "learn.config", "Policy": "models.policy", "init_policy": "learn.policies", "load_policy": "learn.run_dir",
    "build_esn": "models.esn", "fit_readout": "models.esn", "build_feedforward": "models.feedforward",
    "make_rollout": "learn.rollout", "train_and_evaluate": "learn.pipeline",
    # multi-task
    "MultiTaskConfig": "multitask.config", "character_images": "data.character_image",
    # the simulated writer
    "BoardMapping": "sim.board", "Writer": "sim.writer", "WriterConfig": "sim.writer", "MinkIK": "sim.mink_ik",
    "closed_loop": "sim.closed_loop",
}  # fmt: skip

__all__ = sorted([*_error_names, *_EXPORTS])


# A name equal to a subpackage's would shadow it (``from esl_mjx import sim``): never export one.
assert not set(_EXPORTS) & {m.split(".")[0] for m in _EXPORTS.values()}


def __getattr__(name: str):
    target = _EXPORTS.get(name)
    if target is None:
        raise AttributeError(f"module 'esl_mjx' has no attribute {name!r}")
    module, _, attr = target.partition(":")
    value = getattr(importlib.import_module(f"esl_mjx.{module}"), attr or name)
    globals()[name] = value  # cache: the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return __all__
