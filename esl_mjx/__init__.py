"""esl_mjx: the Echo State Layer and a simulated Panda that learns to write.

The public names below are re-exported lazily (PEP 562): ``import esl_mjx`` stays cheap
(no MuJoCo, Flax or JAX import) and sets the XLA CPU flag before JAX starts; the first use
of a name imports its module. Every concept lives in the module named after it:

>>> import esl_mjx
>>> esl_mjx.frechet.__module__, esl_mjx.EchoStateLayer.__module__
('esl_mjx.metrics', 'esl_mjx.esl')
"""

from __future__ import annotations

import importlib

from esl_mjx import _xla_flags  # noqa: F401  (must run before JAX picks its CPU backend)
from esl_mjx.errors import *  # noqa: F403  (errors are light and always needed)
from esl_mjx.errors import __all__ as _error_names

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    # data
    "SHAPES": "lasa", "PAPER_SHAPES": "lasa", "LasaShape": "lasa", "load_shape": "lasa:load",
    "Windows": "windows", "Normaliser": "windows", "make_windows": "windows", "fit_normaliser": "windows",
    "normalise": "windows", "denormalise": "windows",
    # metrics
    "frechet": "metrics", "dtw": "metrics", "dtw_velocity": "metrics", "mean_squared_jerk": "metrics",
    # the layer and its reservoir
    "Reservoir": "reservoir", "build_reservoir": "reservoir", "spectral_radius": "reservoir",
    "EchoStateLayer": "esl", "Fixed": "esl", "contraction": "echo_state",
    # models under one interface
    "RunConfig": "run_config", "Policy": "policy", "init_policy": "policy", "load_policy": "checkpoint",
    "build_esn": "esn", "fit_readout": "esn", "build_feedforward": "feedforward",
    "make_rollout": "rollout", "train_and_evaluate": "experiment",
    # multi-task
    "MultiTaskConfig": "multitask_config", "character_images": "character_image",
    # the simulated writer
    "BoardMapping": "board", "Writer": "writer", "WriterConfig": "writer", "MinkIK": "mink_ik",
    "closed_loop": "sim_loop",
}  # fmt: skip

__all__ = sorted([*_error_names, *_EXPORTS])


# A name equal to a submodule's would shadow it (``from esl_mjx import rollout``): never export one.
assert not set(_EXPORTS) & {m.split(":")[0] for m in _EXPORTS.values()}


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
