"""Default config of the esn model: the grid search's reservoir and ridge (docs/results/esl_recipe.md, "Reservoir hyperparameter search")."""

from esl_mjx.learn.config import RunConfig
from train.configs import ESN_RIDGE, RESERVOIR, TRAINING_DATA

__all__ = ["default_config"]


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="esn", shape=shape, seed=seed, **TRAINING_DATA, **RESERVOIR, ridge=ESN_RIDGE)
