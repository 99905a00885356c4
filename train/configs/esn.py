"""Default config of the esn model: the grid search's reservoir and ridge (docs/results/esl_recipe.md, "Reservoir hyperparameter search")."""

from dataclasses import replace

from esl_mjx.learn.config import RunConfig
from train.configs import ESN_RIDGE, RESERVOIR, base_config

__all__ = ["default_config"]


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    base = base_config("esn", shape, seed)
    return replace(base, reservoir=replace(base.reservoir, **RESERVOIR), readout=replace(base.readout, ridge=ESN_RIDGE))
